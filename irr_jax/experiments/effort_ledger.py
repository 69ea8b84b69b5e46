"""The human-effort ledger (the seed's RQ3): what a person would have done on a real cell for each condition.

    rates = OperatorSeconds(per_outcome_label=3.0)
    rows = ledger(runs, rates)        # runs: `irr_jax.experiments.rq2_report.load_run` values

Every count comes from an artifact, never from prose: the base policy's own files (its `human_effort` record, or
for the checkpoints shipped before that record existed, `SHIPPED_BASE_EFFORT`, keyed by their weights' SHA-256 and
transcribed from the commands in their READMEs), and the run's own logs (training episodes, validation passes) and
reward preparation (bank endpoints, calibration labels, the VIP encoder's demos). What a unit costs a person is a
stated assumption (`OperatorSeconds`), shown in the table: a demonstration at the demos' own mean duration, a
relabelled state (a person's correction of the policy's own state: what DAgger's privileged expert stands in for),
an outcome label (the oracle's reward: one per training episode), a calibration label, an audit (a verified
validation episode used for checkpoint selection), a reset of the scene (every real episode needs one).

The demonstrations behind the bank and the VIP encoder are the base's own (IRR's premise: the demos that trained
pi_0 also make its reward), so they are counted once, in the base's row, and the run rows add only what the run
needed beyond its base.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

# Shipped checkpoints older than the `human_effort` record (their READMEs give the commands that made them):
# the DAgger pi_0 = 245 DART demos (mean attempt 31.7 s) + 104,202 states relabelled by the privileged expert over
# four rounds of 147 rollouts (d1, d1t, d2, d3; docs/benchmarks.md "Visual pi_0 with DAgger"); the first and the
# wrist pi_0 = 245 clean demos (mean 28.0 s), no relabelling.
SHIPPED_BASE_EFFORT = {
    "794f9c2674a3a67579fc760cd58e2a21602647f34590d102f893006d7ad4e5fd": {
        "policy": "assets/policies/visual_pi0_dagger", "demonstrations": 245, "demo_mean_s": 31.7,
        "relabelled_states": 104202, "relabel_rollouts": 588},
    "cde427755324e87a5403a6072acd2b59adf251fffbb6bc6ff6347800c8fbd863": {
        "policy": "assets/policies/visual_pi0", "demonstrations": 245, "demo_mean_s": 28.0,
        "relabelled_states": 0, "relabel_rollouts": 0},
    "2c9b281d4d6c9681e0bd5bfd14c55944bb5fb19244512c3e3ff5979b64737704": {
        "policy": "assets/policies/visual_pi0_wrist", "demonstrations": 245, "demo_mean_s": 28.0,
        "relabelled_states": 0, "relabel_rollouts": 0},
}


@dataclasses.dataclass(frozen=True)
class OperatorSeconds:
    """A person's seconds per unit of effort (stated assumptions; every one is a flag of `irr-jax report`)."""

    per_demonstration: float | None = None  # None: the demos' own mean duration (28-32 s for the shipped sets)
    per_relabelled_state: float = 3.0
    per_outcome_label: float = 3.0
    per_calibration_label: float = 3.0
    per_audit: float = 3.0
    per_reset: float = 10.0

    def validate(self) -> OperatorSeconds:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is not None and not v >= 0:
                raise ValueError(f"OperatorSeconds.{f.name} must be >= 0 s, got {v}")
        return self


def base_effort(checkpoint: str | None) -> dict | None:
    """The base policy's effort: its policy.json `human_effort` record, or `SHIPPED_BASE_EFFORT` by its weights'
    SHA-256; None for a scripted base (privileged, no demos) or an unknown checkpoint."""
    if not checkpoint:
        return None
    meta_path = pathlib.Path(checkpoint) / "policy.json"
    if not meta_path.is_file():
        from irr_jax.envs.assets import ASSET_DIR

        meta_path = ASSET_DIR.parents[1] / checkpoint / "policy.json"  # a path relative to the project
    if not meta_path.is_file():
        return None
    meta = json.loads(meta_path.read_text())
    if meta.get("human_effort"):
        return {"policy": str(checkpoint), **meta["human_effort"]}
    known = SHIPPED_BASE_EFFORT.get(meta.get("weights_sha256", ""))
    return dict(known) if known else None


def _validation_episodes(rows: list[dict]) -> tuple[int, int]:
    """(validation passes, episodes in them) of a training log (its first row is the base alone)."""
    val = [r for r in rows if r.get("layouts") == "validation" and "causes" in r]
    return len(val), sum(int(sum(r["causes"].values())) for r in val)


def run_effort(name: str, rows: list[dict], summary: dict, base: dict | None) -> dict:
    """One run's counts beyond its base (see the module docstring)."""
    episodes = sum(int(r["episodes"]) for r in rows if r.get("episodes") is not None and "wall_s" in r)
    passes, audits = _validation_episodes(rows)
    prep = summary.get("preparation") or {}
    reward = summary.get("reward", name)
    out = {"training_episodes": episodes, "outcome_labels": episodes if reward == "oracle" else 0,
           "calibration_labels": int(prep.get("labels") or 0) if reward != "oracle" else 0,
           "validation_passes": passes, "audits": audits, "resets": episodes + audits,
           "extra_demonstrations": 0, "reward_from": prep.get("kind")}
    if reward == "vip" and prep.get("demos") and base and prep["demos"] > base.get("demonstrations", 0):
        out["extra_demonstrations"] = int(prep["demos"]) - int(base["demonstrations"])
    return out


def seconds(counts: dict, base: dict | None, rates: OperatorSeconds) -> dict:
    """Person-seconds per kind of effort, and their total."""
    demo_s = rates.per_demonstration if rates.per_demonstration is not None else (base or {}).get("demo_mean_s", 28.0)
    parts = {"demonstrations": counts.get("demonstrations", 0) * demo_s,
             "relabelled_states": counts.get("relabelled_states", 0) * rates.per_relabelled_state,
             "relabel_resets": counts.get("relabel_rollouts", 0) * rates.per_reset,
             "outcome_labels": counts.get("outcome_labels", 0) * rates.per_outcome_label,
             "calibration_labels": counts.get("calibration_labels", 0) * rates.per_calibration_label,
             "audits": counts.get("audits", 0) * rates.per_audit,
             "resets": counts.get("resets", 0) * rates.per_reset}
    parts["total"] = sum(parts.values())
    return parts


def ledger(runs: list[tuple[str, list[dict], dict]], rates: OperatorSeconds | None = None) -> dict:
    """{"rates", "rows"}: one row per base policy (its own effort, its evaluation alone) and one per run (the base's
    effort plus the run's, the combined controller's evaluation), with person-seconds and the cost of each
    percentage point of verified success gained over the base."""
    rates = (rates or OperatorSeconds()).validate()
    rows, bases = [], {}
    for name, log, summary in runs:
        checkpoint = (summary.get("base_policy") or {}).get("checkpoint")
        base = base_effort(checkpoint)
        key = checkpoint or "scripted"
        if key not in bases:
            counts = {k: base.get(k, 0) for k in ("demonstrations", "relabelled_states", "relabel_rollouts")} \
                if base else {}
            ev = summary.get("base_eval") or {}
            bases[key] = {"condition": f"base alone ({checkpoint or 'scripted, privileged'})", "kind": "base",
                          "counts": counts, "seconds": seconds(counts, base, rates),
                          "result": {k: ev.get(k) for k in ("successes", "episodes", "success_rate")},
                          "known": base is not None or checkpoint is None}
            rows.append(bases[key])
        extra = run_effort(name, log, summary, base)
        counts = {**bases[key]["counts"], **extra}
        counts["demonstrations"] = counts.get("demonstrations", 0) + extra["extra_demonstrations"]
        ev = summary.get("final_eval") or {}
        result = {k: ev.get(k) for k in ("successes", "episodes", "success_rate")}
        secs = seconds(counts, base, rates)
        row = {"condition": name, "kind": "run", "seed": summary.get("seed"), "reward": summary.get("reward", name),
               "counts": counts, "seconds": secs, "result": result, "known": bases[key]["known"]}
        b = bases[key]["result"].get("success_rate")
        if result.get("success_rate") is not None and b is not None and result["success_rate"] > b:
            gained = 100 * (result["success_rate"] - b)
            row["person_s_per_point_gained"] = (secs["total"] - bases[key]["seconds"]["total"]) / gained
        rows.append(row)
    return {"rates": dataclasses.asdict(rates), "rows": rows}


def ledger_markdown(table: dict) -> list[str]:
    """The ledger as a markdown table (the report's and the README's)."""
    r = table["rates"]
    demo = "the demos' own mean duration" if r["per_demonstration"] is None else f"{r['per_demonstration']:g} s"
    lines = ["", "Human effort per condition (RQ3; person-seconds at the stated rates: a demonstration "
             f"{demo}, a relabelled state {r['per_relabelled_state']:g} s, an outcome label "
             f"{r['per_outcome_label']:g} s, a calibration label {r['per_calibration_label']:g} s, an audit "
             f"{r['per_audit']:g} s, a reset {r['per_reset']:g} s):", "",
             "| condition | demos | relabelled states | outcome labels | calibration labels | audits | resets | "
             "person-hours | verified success (evaluation) | person-s per point gained |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |"]
    for row in table["rows"]:
        c, s, res = row["counts"], row["seconds"], row["result"]
        name = row["condition"] + (f" (seed {row['seed']})" if row.get("seed") is not None else "")
        ok = "" if row["known"] else " (base effort unknown)"
        succ = (f"{res['successes']}/{res['episodes']}" if res.get("successes") is not None else "—")
        per = row.get("person_s_per_point_gained")
        lines.append(f"| {name}{ok} | {c.get('demonstrations', 0):,} | {c.get('relabelled_states', 0):,} | "
                     f"{c.get('outcome_labels', 0):,} | {c.get('calibration_labels', 0):,} | {c.get('audits', 0):,} | "
                     f"{c.get('resets', 0) + c.get('relabel_rollouts', 0):,} | {s['total'] / 3600:.1f} | {succ} | "
                     f"{'—' if per is None else f'{per:,.0f}'} |")
    return lines
