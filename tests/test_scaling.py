"""Issue 18's tools on the CPU: the scaling benchmark's efficiency arithmetic and device parsing, and the
multi-host path (two jax.distributed processes, gloo) against one process driving two devices."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from irr_jax.cli.bench.multiprocess import compare, max_difference
from irr_jax.perf.scaling import device_counts, meets_targets, scaling_efficiency


def test_scaling_efficiency_against_hand_computed_ratios():
    rows = [{"devices": 1, "env_steps_per_s": 100.0, "update_samples_per_s": 40.0},
            {"devices": 2, "env_steps_per_s": 190.0, "update_samples_per_s": 60.0},
            {"devices": 8, "env_steps_per_s": 640.0}]
    out = scaling_efficiency(rows)
    assert [r["env_steps_efficiency"] for r in out] == pytest.approx([1.0, 0.95, 0.8])
    assert out[1]["update_samples_efficiency"] == pytest.approx(0.75)
    assert "update_samples_efficiency" not in out[2]  # a rate the row lacks is not invented
    assert "env_steps_efficiency" not in rows[1]  # the input rows are not modified
    assert meets_targets(out, "env_steps") == {"2": True, "8": True}
    assert meets_targets(out, "update_samples") == {"2": False}
    with pytest.raises(ValueError, match="exactly one 1-device row"):
        scaling_efficiency(rows[1:])
    with pytest.raises(ValueError, match="nothing to scale against"):
        scaling_efficiency([{"devices": 1, "env_steps_per_s": 0.0}, rows[1]])


def test_device_counts_parse_and_refuse_what_the_host_lacks():
    assert device_counts("all", 8) == [1, 2, 4, 8]
    assert device_counts("all", 6) == [1, 2, 4, 6]
    assert device_counts("2,4", 4) == [1, 2, 4]  # 1 is always measured: the reference
    with pytest.raises(ValueError, match=r"outside 1\.\.2"):
        device_counts("1,4", 2)
    with pytest.raises(ValueError, match="comma-separated integers"):
        device_counts("two", 2)


def test_compare_flags_disagreement_structure_and_a_run_that_never_moved():
    a = [np.zeros((2, 3)), np.ones(4)]
    run = {"actor": a, "critic": a, "actor_init": [x - 1.0 for x in a], "updates": 5}
    same = compare([run, run], run, atol=1e-4)
    assert same["agree"] and same["max_abs_diff_vs_single_process"] == 0.0 and same["actor_moved"] == 1.0
    off = {**run, "critic": [a[0] + 1e-3, a[1]]}
    bad = compare([run, off], run, atol=1e-4)
    assert not bad["agree"] and bad["max_abs_diff_between_processes"] == pytest.approx(1e-3)
    assert not compare([run], {**run, "actor_init": a}, atol=1e-4)["agree"]  # nothing learned: no evidence
    assert not compare([{**run, "updates": 4}], run, atol=1e-4)["agree"]
    with pytest.raises(ValueError, match="differ in structure"):
        max_difference(a, [np.zeros((3, 2)), np.ones(4)])


def test_two_distributed_processes_agree_with_one_process_on_two_devices(tmp_path):
    """jax.distributed.initialize with two CPU processes (gloo), one device each: the sharded SAC run's
    parameters equal the one-process two-device run's, and both processes hold the same replicated copy."""
    out = tmp_path / "mp.json"
    res = subprocess.run([sys.executable, "-m", "irr_jax.cli.bench.multiprocess", "--processes", "2",
                          "--platform", "cpu", "--epochs", "1", "--timeout", "300", "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    rep = json.loads(out.read_text())
    assert rep["global_devices"] == 2 and rep["local_devices_per_process"] == 1 and rep["env_devices"] == 2
    assert rep["agree"] and rep["updates"] > 0
    assert rep["max_abs_diff_vs_single_process"] <= 1e-4 and rep["max_abs_diff_between_processes"] <= 1e-4
