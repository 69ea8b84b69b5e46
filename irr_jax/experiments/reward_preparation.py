"""What each RQ2 reward needed before the learner's first step: labels and compute (the seed records labelling effort).

    oracle           a verified outcome label on every training episode (the human label's stand-in), no preparation
    irr, irr-decision  the demo bank (eq. 2) and its eta: endpoints, labels behind eta (0 when positive-only), the
                     bank builder's wall clock
    irr-calibrated   the same, with eta calibrated on labelled attempts: their count and the calibration's wall clock
    vip              the external encoder trained with the VIP objective: its demos, frames, steps, wall clock, device

`reward_preparation(flags)` reads the artifacts a run's flags name (BANK.report.json and BANK.command.json beside a
bank, VIP_DIR/vip.json); `irr-jax train` writes its result as OUT/reward_preparation.json, so a run directory keeps
its reward's provenance after the bank it used is gone. The report (`irr_jax.experiments.rq2_report`) adds the
oracle's label count from the run's own log.
"""

from __future__ import annotations

import datetime
import json
import pathlib

FILE = "reward_preparation.json"


def _read(path: pathlib.Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _wall_s(command: dict | None) -> float | None:
    """Seconds between a command record's started and finished stamps (`irr_jax.cli.run_record`)."""
    if not command or not command.get("started") or not command.get("finished"):
        return None
    t0, t1 = (datetime.datetime.fromisoformat(command[k]) for k in ("started", "finished"))
    return (t1 - t0).total_seconds()


def read_bank_report(bank: str | pathlib.Path) -> dict | None:
    """The report its builder wrote beside the bank (BANK.report.json: `irr-jax bank` or `irr-jax calibrate`), None
    when there is none."""
    return _read(pathlib.Path(f"{bank}.report.json"))


def bank_preparation(bank: str | pathlib.Path, report: dict | None = None) -> dict:
    """The bank's endpoints, its eta (per task, or the calibrated one) and the rule and labels behind it, and the wall
    clock that made it. `report` replaces BANK.report.json (e.g. a copy kept with the results); missing artifacts give
    None fields, never an error."""
    rep = report if report is not None else read_bank_report(bank)
    out = {"kind": "bank", "bank": str(bank), "endpoints": None, "labels": None, "eta_rule": None, "eta": None,
           "build_s": _wall_s(_read(pathlib.Path(f"{bank}.command.json"))), "calibration_s": None}
    if rep is None:
        out["note"] = f"no report beside the bank ({bank}.report.json)"
        return out
    if "calibrated" in rep:  # irr-jax calibrate --calibrate: eta from the labelled attempts it rolled out
        cal = rep["calibrated"]
        out.update(labels=cal.get("labels_used"), eta_rule=cal.get("rule"), eta=cal.get("eta"),
                   calibration_s=rep.get("total_s"), from_bank=cal.get("from_bank"))
        if cal.get("from_bank"):  # the endpoints and the build are the bank it was calibrated from
            src = bank_preparation(cal["from_bank"])
            out.update(endpoints=src["endpoints"], build_s=out["build_s"] or src["build_s"])
        return out
    tasks = rep.get("tasks", {})
    out.update(endpoints=sum(int(t.get("bank_endpoints", 0)) for t in tasks.values()),
               labels=sum(int(t.get("labels_used") or 0) for t in tasks.values()),
               eta_rule=", ".join(sorted({str(t.get("rule")) for t in tasks.values()})),
               eta={g: t.get("eta") for g, t in tasks.items()})
    return out


def vip_preparation(vip_dir: str | pathlib.Path) -> dict:
    """The VIP encoder's own training: demos, frames, steps, wall clock and device, from VIP_DIR/vip.json."""
    meta = _read(pathlib.Path(vip_dir) / "vip.json")
    if meta is None:
        return {"kind": "vip", "vip": str(vip_dir), "note": f"no {pathlib.Path(vip_dir) / 'vip.json'}"}
    rep = meta.get("report", {})
    return {"kind": "vip", "vip": str(vip_dir), "labels": 0, "demos": rep.get("train_demos"),
            "frames": rep.get("frames"), "steps": rep.get("steps"), "train_s": rep.get("train_wall_s"),
            "device": rep.get("device"), "heldout_spearman": rep.get("heldout", {}).get("spearman_d_vs_time_to_go")}


def reward_preparation(flags: dict, bank_report: dict | None = None) -> dict:
    """What a run's reward (its `irr-jax train` flags) needed before training."""
    reward = flags.get("reward")
    if reward in ("irr", "irr-decision", "irr-calibrated") and flags.get("bank"):
        return {"reward": reward, **bank_preparation(flags["bank"], bank_report)}
    if reward == "vip" and flags.get("vip"):
        return {"reward": reward, **vip_preparation(flags["vip"])}
    if reward == "oracle":
        return {"reward": reward, "kind": "labels", "note": "a verified outcome label on every training episode"}
    return {"reward": reward, "kind": "none"}


def load_preparation(run_dir: pathlib.Path, flags: dict) -> dict:
    """OUT/reward_preparation.json when the run wrote one, else what its flags' artifacts say now."""
    return _read(run_dir / FILE) or reward_preparation(flags)


def preparation_markdown(table: list[dict]) -> list[str]:
    """The report's table: per run, the labels and the compute its reward needed (rows without one are skipped)."""
    rows = [r for r in table if r.get("preparation")]
    if not rows:
        return []
    lines = ["", "What each reward needed before training (labels count the outcome labels a person would give):", "",
             "| run | reward | labels | prepared from | preparation wall clock |", "| --- | --- | ---: | --- | --- |"]
    for r in rows:
        p = r["preparation"]
        labels = "—" if p.get("labels") is None else f"{p['labels']:,}"
        if p.get("kind") == "labels":
            what, wall = "verified success of each training episode", "—"
        elif p.get("kind") == "bank":
            what = f"bank {p['bank']}" + (f", {p['endpoints']} demo endpoints" if p.get("endpoints") else "") + \
                (f", eta: {p['eta_rule']}" if p.get("eta_rule") else "")
            parts = [f"build {p['build_s']:.0f} s" if p.get("build_s") is not None else None,
                     f"calibration {p['calibration_s']:.0f} s" if p.get("calibration_s") is not None else None]
            wall = ", ".join(x for x in parts if x) or p.get("note", "—")
        elif p.get("kind") == "vip":
            what = f"VIP encoder {p['vip']}" + (f": {p['demos']} demos, {p['frames']:,} frames, {p['steps']:,} steps"
                                                if p.get("frames") else "")
            wall = f"training {p['train_s']:.0f} s ({p.get('device')})" if p.get("train_s") else p.get("note", "—")
        else:
            what, wall = "—", "—"
        lines.append(f"| {r['run']} | {p.get('reward')} | {labels} | {what} | {wall} |")
    return lines
