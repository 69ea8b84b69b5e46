"""No run is silently overwritten (issue 46, point 2): a command refuses a folder that holds another run unless
--overwrite (or --resume of that same run), and a refusal writes nothing, its run record included.

Every case here is refused before anything loads or compiles: seconds."""

from __future__ import annotations

import json

import pytest

from irr_jax.cli.main import main


def _old_run(tmp_path, envs: int = 4):
    """A folder as `irr-jax train --seed 0 --envs 4` leaves it (config, record, log, a checkpoint step)."""
    run = tmp_path / "ref"
    (run / "ckpt" / "40").mkdir(parents=True)

    flags = {"envs": envs, "seed": 0, "out": str(run), "resume": False}
    (run / "config.json").write_text(json.dumps({"flags": flags}))
    (run / "command.json").write_text('{"command": ["irr-jax", "train", "--seed", "0"]}')
    (run / "progress.jsonl").write_text('{"env_steps": 0}\n')
    return run


def _snapshot(run):
    return {p.relative_to(run).as_posix(): p.read_bytes() if p.is_file() else None for p in sorted(run.rglob("*"))}


def _one_error_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("extra, message", [
    (["--seed", "7"], "already holds a run or other files"),
    (["--eval-every", "0"], "--eval-every must be >= 1, got 0"),
    (["--resume", "--overwrite"], "give one of them"),
])
def test_train_into_another_run_is_refused_and_writes_nothing(extra, message, tmp_path, capsys):
    run = _old_run(tmp_path)
    before = _snapshot(run)
    assert main(["train", "--out", str(run), *extra]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("error: ") and message in line, line
    assert _snapshot(run) == before  # config.json and command.json are the old run's still


def test_resume_must_be_the_same_run(tmp_path, capsys):
    run = _old_run(tmp_path, envs=4)
    before = _snapshot(run)
    assert main(["train", "--out", str(run), "--resume", "--envs", "8", "--seed", "0"]) == 2
    line = _one_error_line(capsys)
    assert "--envs was 4" in line and "got 8" in line, line
    assert _snapshot(run) == before


def test_resume_of_a_run_without_a_checkpoint_is_refused(tmp_path, capsys):
    run = _old_run(tmp_path)
    (run / "ckpt" / "40").rmdir()
    assert main(["train", "--out", str(run), "--resume", "--envs", "4", "--seed", "0"]) == 2
    assert "has no checkpoint yet" in _one_error_line(capsys)


def test_overwrite_clears_only_the_runs_own_outputs(tmp_path):
    from irr_jax.cli.run_folder import clear_run_outputs
    from irr_jax.cli.train import RUN_OUTPUTS

    run = _old_run(tmp_path)
    (run / "notes.txt").write_text("mine")
    clear_run_outputs(run, RUN_OUTPUTS)
    assert sorted(p.name for p in run.iterdir()) == ["notes.txt"]


def test_the_main_job_into_another_job_is_refused(tmp_path, capsys):
    """`irr-jax run --seed 1` into a folder that holds a job (the default runs/main, say) is refused whole."""
    job = tmp_path / "main"
    (job / "train").mkdir(parents=True)
    (job / "summary.json").write_text("{}")
    before = _snapshot(job)
    assert main(["run", "--seed", "1", "--out", str(job)]) == 2
    assert "already holds a run" in _one_error_line(capsys)
    assert main(["run", "--resume", "--overwrite", "--out", str(job)]) == 2
    assert "give one of them" in _one_error_line(capsys)
    assert _snapshot(job) == before


def test_a_bank_over_another_bank_is_refused(tmp_path, capsys):
    (tmp_path / "b.json").write_text("{}")
    assert main(["bank", "--data", str(tmp_path / "nodata"), "--policy", "p", "--out", str(tmp_path / "b")]) == 2
    line = _one_error_line(capsys)
    assert line == f"error: {tmp_path / 'b.json'} already exists (a bank); pass --overwrite to replace it", line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json"]  # no run record beside it either
    assert main(["bank", "--data", str(tmp_path / "nodata"), "--policy", "p", "--out", str(tmp_path / "b"),
                 "--overwrite"]) == 2  # past the guard: the missing demos are what stops it now
    assert "nodata" in _one_error_line(capsys)


@pytest.mark.parametrize("argv, existing, what", [
    (["windows", "--data", "{tmp}/nodata", "--out", "{tmp}/w"], "w.npz", "a window export"),
    (["train-vip", "--data", "{tmp}/nodata", "--out", "{tmp}/vip"], "vip/vip.json", "a VIP encoder"),
    (["calibrate", "--policy", "{tmp}/nopolicy", "--bank", "{tmp}/b", "--calibrate", "{tmp}/cal"], "cal.json",
     "a bank"),
])
def test_other_outputs_are_not_replaced_without_overwrite(argv, existing, what, tmp_path, capsys):
    target = tmp_path / existing
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text("{}")
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    assert _one_error_line(capsys) == f"error: {target} already exists ({what}); pass --overwrite to replace it"
    assert target.read_text() == "{}"
    assert main([*argv, "--overwrite"]) == 2  # past the guard: the missing inputs stop it now
    assert "already exists" not in _one_error_line(capsys)


def test_train_base_into_another_run_is_refused(tmp_path, capsys):
    run = tmp_path / "pi0"
    run.mkdir()
    (run / "progress.jsonl").write_text("{}\n")
    assert main(["train-base", "--data", str(tmp_path / "nodata"), "--out", str(run)]) == 2
    assert "already holds a run" in _one_error_line(capsys)
    assert main(["train-base", "--data", str(tmp_path / "nodata"), "--out", str(tmp_path / "new"), "--resume"]) == 2
    assert "holds no run to continue" in _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pi0"]


# (argv, the output already there, how the refusal names it, flags that stop the command right past the guard)
TAKEN = [
    (["report", "--run", "a={tmp}/norun", "--out", "{tmp}/rep"], "rep/report.md", "dir", []),
    (["video", "--out", "{tmp}/vid"], "vid/episode.mp4", "dir", ["--layout", "99"]),
    (["ablation", "--from", "{tmp}/nods", "--demos", "wrist={tmp}/nodemos", "--policy", "{tmp}/nopolicy", "--out",
      "{tmp}/abl"], "abl/ablation.json", "dir", []),
    (["eval", "{tmp}/nockpt", "--out", "{tmp}/e.json"], "e.json", "an evaluation", []),
    (["eval-base", "--policy", "visual", "--checkpoint", "{tmp}/nopolicy", "--out", "{tmp}/eb.json"], "eb.json",
     "an evaluation", []),
    (["export-parity", "{tmp}/nockpt", "--out", "{tmp}/ep.json"], "ep.json", "a parity report", []),
    (["probe", "--backbone", "{tmp}/nobb", "--out", "{tmp}/p.json"], "p.json", "a probe report",
     ["--train-scenes", "5"]),
    (["bench", "reward", "--quick", "--out", "{tmp}/r.json"], "r.json", "a benchmark report", None),
    (["bench", "env", "--out", "{tmp}/env.json"], "env.json", "a benchmark report", None),
    (["layout-difficulty", "--policy", "visual", "--checkpoint", "{tmp}/nopolicy", "--out", "{tmp}/ld"],
     "ld/notes.txt", "dir", []),
    (["pretrain", "--out", "{tmp}/bb"], "bb/summary.json", "dir", ["--cameras", "bogus"]),
]


@pytest.mark.parametrize("argv, existing, what, past", TAKEN, ids=[t[0][0] + (" " + t[0][1] if t[0][0] == "bench"
                                                                                   else "") for t in TAKEN])
def test_outputs_of_the_other_commands_are_not_replaced_without_overwrite(argv, existing, what, past, tmp_path,
                                                                          capsys):
    """report/video/ablation/layout-difficulty (a folder) and eval/eval-base/export-parity/probe/bench --out (a
    file) refuse an output that is
    there already, one line and exit 2 before anything loads, and leave it as it was, with no run record."""
    target = tmp_path / existing
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text("{}")
    before = _snapshot(tmp_path)
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    line = _one_error_line(capsys)
    if what == "dir":
        out = target.parent
        assert line.startswith(f"error: --out {out} already holds a run or other files ({target.name}); pass "
                               "--overwrite to replace them"), line  # layout-difficulty adds "or --resume ..."
    else:
        assert line == f"error: {target} already exists ({what}); pass --overwrite to replace it", line
    assert _snapshot(tmp_path) == before
    if past is not None:  # past the guard: a missing input or a bad flag stops it now
        assert main([*argv, "--overwrite", *past]) == 2
        assert "already" not in _one_error_line(capsys)


def test_layout_difficulty_resume_needs_its_runs(tmp_path, capsys):
    """--resume of a folder without runs.json is refused (no fresh run by surprise); runs.json without --resume too."""
    argv = ["layout-difficulty", "--policy", "visual", "--checkpoint", str(tmp_path / "nopolicy")]
    assert main([*argv, "--out", str(tmp_path / "new"), "--resume"]) == 2
    assert "holds no run to continue (no runs.json)" in _one_error_line(capsys)
    (tmp_path / "ld").mkdir()
    (tmp_path / "ld" / "runs.json").write_text("{}")
    assert main([*argv, "--out", str(tmp_path / "ld")]) == 2
    assert "pass --overwrite to replace them or --resume" in _one_error_line(capsys)
    assert main([*argv, "--out", str(tmp_path / "ld"), "--resume"]) == 2  # past the guard: the missing policy
    assert "nopolicy" in _one_error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ld"]
