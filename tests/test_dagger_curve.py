"""scripts/pi0_dagger_curve.py: each point runs the shipped DAgger recipe on the first N demos (its stages in order,
each fine-tune from the last policy on every relabelled file so far), its pi_0 is the last stage's with the
validation score train-base gave it, the curve continues where it stopped, and bad input is refused. The stages
themselves (`irr-jax train-base`, `relabel`) are tested in their own modules; here a fake dispatch stands in."""

from __future__ import annotations

import importlib.util
import json
import pathlib

import pytest


@pytest.fixture(scope="module")
def curve(load_script):
    return load_script("pi0_dagger_curve")


def _pairs(argv):
    """A command's --flag value pairs (its one valueless flag, --wrist, left out)."""
    rest = [a for a in argv[1:] if a != "--wrist"]
    return dict(zip(rest[::2], rest[1::2], strict=False))


def _fake_dispatch(calls, fail_at=None):
    def dispatch(argv):
        calls.append(argv)
        flags = _pairs(argv)
        if fail_at is not None and len(calls) == fail_at:
            return 1
        if argv[0] == "relabel":
            pathlib.Path(flags["--out"]).write_bytes(b"rows")
        elif argv[0] == "train-base":
            out = pathlib.Path(flags["--out"])
            (out / "policy").mkdir(parents=True)
            steps = int(flags["--steps"])
            k = steps // 100  # each stage its own validation score (train-base's, on the 50 validation layouts)
            (out / "summary.json").write_text(json.dumps({"train_frames": 10 * steps, "train_episodes": 7,
                                                          "best_val_l1": 1.0 / steps, "validation_eval": {
                "successes": k, "episodes": 50, "success_rate": k / 50, "wilson95": [k / 100, k / 40],
                "causes": {"success": k, "timeout": 50 - k}}}))
        return 0
    return dispatch


def _data(tmp_path, cameras=("third_person", "wrist")):
    """A dataset's info.json with these video features (both: `irr-jax demos --camera both`)."""
    (tmp_path / "demos" / "meta").mkdir(parents=True, exist_ok=True)
    features = {f"observation.images.{c}": {"dtype": "video"} for c in cameras}
    (tmp_path / "demos" / "meta" / "info.json").write_text(json.dumps({"features": features}))
    return str(tmp_path / "demos")


def test_each_point_runs_the_recipe_in_order_and_resumes(curve, tmp_path, monkeypatch):
    cli = importlib.import_module("irr_jax.cli.main")

    calls = []
    monkeypatch.setattr(cli, "main", _fake_dispatch(calls))
    out = tmp_path / "curve"
    argv = ["--data", _data(tmp_path), "--counts", "25", "--rollouts", "4", "--step-scale", "0.5", "--out", str(out)]
    assert curve.main(argv) == 0
    names = [c[0] for c in calls]
    assert names == ["train-base", "relabel", "train-base", "relabel", "train-base", "relabel", "train-base",
                     "train-base", "train-base"]  # no second evaluation: train-base scored each stage already
    flags = [_pairs(c) for c in calls]
    root = out / "n25"
    assert all(f["--max-episodes"] == "25" for f, n in zip(flags, names, strict=True) if n == "train-base")
    assert all("--wrist" in c for c in calls if c[0] == "train-base")  # the second view, from --data itself
    assert flags[0]["--steps"] == "2000" and "--init" not in calls[0]  # round 0: 4,000 steps, halved; from scratch
    assert flags[1] == {"--policy": str(root / "d0" / "policy"), "--out": str(root / "r1.npz"), "--episodes": "4",
                        "--expert-fraction": "0.3", "--seed": "1"}
    # round 3 fine-tunes round 2's policy on all three relabelled files; the gripper fine-tunes chain after it
    r3 = calls[6]
    assert flags[6]["--init"] == str(root / "d2" / "policy")
    assert r3[r3.index("--relabelled") + 1:r3.index("--relabelled") + 4] == [str(root / f"r{i}.npz") for i in (1, 2, 3)]
    assert flags[7]["--gripper-weight"] == "5" and flags[8]["--init"] == str(root / "d3g" / "policy")
    doc = json.loads((out / "curve.json").read_text())
    (point,) = doc["points"]
    # the point's pi_0 is the last stage's (1,600 steps, halved: 8/50), with the score train-base gave it
    assert point["policy"] == str(root / "d3g20" / "policy")
    assert point["validation"] == {"successes": 8, "episodes": 50, "success_rate": 0.16, "wilson95": [0.08, 0.2],
                                   "causes": {"success": 8, "timeout": 42}}
    assert [s["validation_successes"] for s in point["stages"] if "validation_successes" in s] == \
        [20, 10, 13, 19, 11, 8]
    assert [s["stage"] for s in point["stages"]][-1] == "d3g20" and point["stages"][0]["best_val_l1"] == 1 / 2000
    assert (out / "curve.png").exists()
    calls.clear()  # everything exists: a second run only adds the new point
    assert curve.main([*argv[:3], "25,50", *argv[4:]]) == 0
    assert len(calls) == 9 and all(str(out / "n50") in " ".join(c) for c in calls)
    assert [p["demos"] for p in json.loads((out / "curve.json").read_text())["points"]] == [25, 50]


def test_a_failed_stage_stops_the_curve_and_keeps_what_was_done(curve, tmp_path, monkeypatch, capsys):
    cli = importlib.import_module("irr_jax.cli.main")

    calls = []
    monkeypatch.setattr(cli, "main", _fake_dispatch(calls, fail_at=3))
    out = tmp_path / "curve"
    assert curve.main(["--data", _data(tmp_path), "--counts", "25", "--rollouts", "2", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "error: n=25, stage d1: irr-jax train-base ended with exit 1" in err and "continues" in err
    assert (out / "n25" / "d0" / "summary.json").exists() and (out / "n25" / "r1.npz").exists()
    calls.clear()
    monkeypatch.setattr(cli, "main", _fake_dispatch(calls))
    assert curve.main(["--data", _data(tmp_path), "--counts", "25", "--rollouts", "2", "--out", str(out)]) == 0
    assert calls[0][0] == "train-base" and "d1" in calls[0][calls[0].index("--out") + 1]  # resumes at d1


@pytest.mark.parametrize("extra, message", [
    (["--counts", "25,x"], "--counts must be comma-separated integers"),
    (["--counts", "0"], "counts >= 1"),
    (["--rollouts", "0"], "--rollouts >= 1"),
])
def test_bad_input_is_refused(curve, extra, message, tmp_path, capsys):
    assert curve.main(["--data", _data(tmp_path), "--out", str(tmp_path / "c"), *extra]) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "c").exists()


def test_missing_data_is_refused(curve, tmp_path, capsys):
    assert curve.main(["--data", str(tmp_path / "none"), "--out", str(tmp_path / "c")]) == 2
    assert "no meta/info.json" in capsys.readouterr().err
    # one view and no --wrist-data: the recipe's second image is missing
    assert curve.main(["--data", _data(tmp_path, ("third_person",)), "--out", str(tmp_path / "c")]) == 2
    assert "sees both cameras" in capsys.readouterr().err and not (tmp_path / "c").exists()


def test_points_of_an_earlier_curve_join_this_one_only_with_its_recipe(curve, tmp_path, monkeypatch, capsys):
    cli = importlib.import_module("irr_jax.cli.main")

    monkeypatch.setattr(cli, "main", _fake_dispatch([]))
    first = tmp_path / "first"
    assert curve.main(["--data", _data(tmp_path), "--counts", "100", "--rollouts", "2", "--out", str(first)]) == 0
    out = tmp_path / "second"
    argv = ["--data", _data(tmp_path), "--counts", "25", "--rollouts", "2", "--out", str(out),
            "--with-points", str(first / "curve.json")]
    assert curve.main(argv) == 0
    points = json.loads((out / "curve.json").read_text())["points"]
    assert [p["demos"] for p in points] == [25, 100]
    assert "source" not in points[0] and points[1]["source"] == str(first / "curve.json")
    # another recipe (here: other rollouts per round) is refused, and nothing is run
    assert curve.main([*argv[:5], "3", *argv[6:]]) == 2
    assert "another recipe (rollouts differ)" in capsys.readouterr().err
