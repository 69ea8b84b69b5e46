"""A dataset irr-jax writes, read by LeRobot's own `LeRobotDataset` (issue 14). Opt-in (`-m lerobot`): lerobot pins
torch and PyAV versions of its own, so it lives in an environment of its own, named by IRR_JAX_LEROBOT_PYTHON
(docs/data.md):

    python3 -m venv .venv-lerobot && .venv-lerobot/bin/pip install "lerobot==0.4.4" "torch>=2.9,<2.11" \
        "torchvision>=0.24,<0.26"
    IRR_JAX_LEROBOT_PYTHON=.venv-lerobot/bin/python python -m pytest -m lerobot tests/test_lerobot_compat.py

Selected without that interpreter (and without lerobot in this one), the test fails: it never skips."""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.lerobot


def _lerobot_python() -> str:
    given = os.environ.get("IRR_JAX_LEROBOT_PYTHON")
    if given:
        return given
    if importlib.util.find_spec("lerobot") is not None:
        return sys.executable
    pytest.fail("no lerobot: set IRR_JAX_LEROBOT_PYTHON to an interpreter that has it (this module's docstring)")


def test_lerobot_reads_what_irr_jax_writes(tmp_path):
    from test_data import write_synthetic

    eps = write_synthetic(tmp_path / "ds", 3, other_task=1)
    reader = pathlib.Path(__file__).parent / "_lerobot_reader.py"
    res = subprocess.run([_lerobot_python(), str(reader), str(tmp_path / "ds"), "observation.images.third_person"],
                         capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    lengths = [len(ep.state) for ep in eps]
    assert got["num_episodes"] == 3 and got["num_frames"] == sum(lengths) and got["fps"] == 5
    assert {"observation.images.third_person", "observation.state", "action", "timestamp"} <= set(got["features"])
    assert got["episode_index"] == [e for e, n in enumerate(lengths) for _ in range(n)]
    assert got["frame_index"] == [i for n in lengths for i in range(n)]
    np.testing.assert_allclose(got["timestamp"], [i / 5 for n in lengths for i in range(n)], atol=1e-6)
    assert got["task"] == [ep.task for ep in eps for _ in range(len(ep.state))]
    np.testing.assert_array_equal(np.asarray(got["state"], np.float32), np.concatenate([ep.state for ep in eps]))
    np.testing.assert_array_equal(np.asarray(got["action"], np.float32), np.concatenate([ep.action for ep in eps]))
    decoded = np.asarray(got["image_hwc_255"])
    assert decoded.shape == (3, 32, 32, 3)
    assert np.abs(decoded - eps[0].frames[:3]).mean() < 3.0  # H.264 at crf 15, as irr-jax's own reader sees it
