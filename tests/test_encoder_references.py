"""The stored encoder references equal a fresh build with timm and transformers (`pytest -m parity`).

    pip install -e ".[test,parity]" && python -m pytest -m parity

Rebuilds everything tests/make_encoder_references.py writes, in memory, and compares it with
tests/data/encoder_references.npz: a timm / transformers upgrade that changes these models' numerics, or an edit of
the script not followed by a rerun, fails here. Without torch, timm or transformers the tests fail (plain imports,
no skip): a run that asks for the parity check gets it or an error. Also: torch `.pt` state dicts still load.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _encoder_refs import References, from_bf16_bits

pytestmark = pytest.mark.parity


def test_stored_references_equal_a_fresh_build():
    import make_encoder_references as gen  # imports torch, timm and transformers

    arrays, meta = gen.build()
    stored = References()
    versions = (f"stored with {json.dumps(stored.meta['versions'], sort_keys=True)}, "
                f"rebuilt with {json.dumps(meta['versions'], sort_keys=True)}")
    assert sorted(arrays) == sorted(stored.arrays), versions
    # weights, inputs and counts: exactly (torch's CPU generator and NumPy's PCG64 are the same everywhere);
    # features: to float32 rounding of another CPU's kernels
    for key in ("state_keys", "full_size"):
        assert json.loads(json.dumps(meta[key])) == stored.meta[key], f"meta[{key!r}] differs ({versions})"
    for k, v in arrays.items():
        assert v.dtype == stored[k].dtype and v.shape == stored[k].shape, k
        if k.startswith("ref/"):
            np.testing.assert_allclose(v, stored[k], rtol=1e-5, atol=1e-6 * np.abs(v).max(),
                                       err_msg=f"{k} ({versions})")
        elif k.startswith("sd/"):  # bfloat16 bits: compared as values
            np.testing.assert_array_equal(from_bf16_bits(v).astype(np.float32),
                                          from_bf16_bits(stored[k]).astype(np.float32), err_msg=f"{k} ({versions})")
        else:
            np.testing.assert_array_equal(v, stored[k], err_msg=f"{k} ({versions})")


def test_torch_state_dict_loads(tmp_path):
    """A `.pt` state dict (torch installed): the same parameters as from the stored arrays."""
    import torch

    from irr_jax.encoders import create, params_hash

    state = References().state("timm_dino")
    torch.save({k: torch.from_numpy(v).to(torch.bfloat16) for k, v in state.items()}, tmp_path / "dino.pt")
    enc = create("tiny_dinov2")
    assert params_hash(enc.load(str(tmp_path / "dino.pt"), naming="timm")) == params_hash(
        enc.load(state, naming="timm"))
