"""scripts/split_wheels.py: wheels spread over folders of at most --max-mb, big ones cut into parts that join back
bit for bit (what scripts/gpu_session.sh does on the device), with the sha256 the join is checked against."""

from __future__ import annotations

import hashlib
import json

import pytest


@pytest.fixture(scope="module")
def split(load_script):
    return load_script("split_wheels")


def test_plan_fills_folders_in_order_and_cuts_what_does_not_fit(split):
    assert split.plan({"a.whl": 3, "b.whl": 10, "c.whl": 1}, room=4) == [
        [("a.whl", 0, 3), ("b.whl", 0, 1)], [("b.whl", 1, 4)], [("b.whl", 5, 4)], [("b.whl", 9, 1), ("c.whl", 0, 1)]]


def test_parts_join_back_and_carry_their_sha256(split, tmp_path, capsys):
    big = (bytes(range(256)) * 5000)[: 1_100_000]  # 1.05 MiB
    (tmp_path / "big-1.0-py3-none-any.whl").write_bytes(big)
    (tmp_path / "small-1.0-py3-none-any.whl").write_bytes(b"x" * 1000)
    prefix = str(tmp_path / "p")
    wheels = [str(tmp_path / "small-1.0-py3-none-any.whl"), str(tmp_path / "big-1.0-py3-none-any.whl")]
    assert split.main([*wheels, "--max-mb", "0.5", "--out", prefix]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report) == 3 and all(f["bytes"] <= 0.5 * 2**20 + 200 for f in report)  # + the sha256 file
    assert (tmp_path / "p1" / "small-1.0-py3-none-any.whl").read_bytes() == b"x" * 1000  # whole where it fits
    parts = sorted(tmp_path.glob("p*/big-1.0-py3-none-any.whl.part-*-of-3"), key=lambda p: p.name)
    assert b"".join(p.read_bytes() for p in parts) == big
    sha = (tmp_path / "p1" / "big-1.0-py3-none-any.whl.sha256").read_text().split()[0]
    assert sha == hashlib.sha256(big).hexdigest()
    assert split.main([str(tmp_path / "missing.whl"), "--max-mb", "1"]) == 2
    assert "wheel files" in capsys.readouterr().err
