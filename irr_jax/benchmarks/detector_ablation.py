"""The seed's ablations of IRR's success detector on the near-miss benchmark, every variant at one operating point.

    result = detector_ablation(views, demos, phi, AblationConfig())     # views: {camera: read_dataset(...)}
    irr-jax ablation --from data/nm_third --from data/nm_wrist --demos third_person=data/w_third \\
        --demos wrist=data/w_wrist --policy assets/policies/visual_pi0_dagger --out docs/results/ablation

Each variant is a reference bank built exactly as the main job builds its own (`build_demo_bank`: the successful
demo endpoints outside the held-out sessions, tau from other sessions' endpoints, the gripper gate and the
stillness gate of `AblationConfig`) and scored by the learner's own reward (`score_irr`, eq. 5). It changes one
thing of the default recipe (`AblationConfig`'s camera, pooling, window m and bank). Its operating point: the eta
that accepts `sensitivity` (90 %) of the held-out session's successful demo windows (a sitting the bank never saw),
scored by the same reward; at that eta every failure category's FPR (Wilson 95 %) and the benchmark successes'
sensitivity, beside the AUC and the object-absent control's paired difference. The rows (seed section 6.1):

1. reference: a single reference (the medoid of the bank's endpoints, k = 1) against the bank;
2. features: global (mean, max) against spatial (grid 2 x 2, grid 4 x 4) pooling;
3. persistence: a single frame (m = 1) against eq. 5's window minimum (m = 3);
4. threshold: positive-only eta (leave one session out, no label) against a calibrated eta (`threshold_calibrated`
   on every other window of each category, labelled; both judged on the remaining windows): the one row whose eta
   is its rule's, not the operating point;
5. cores: phi is the cell's one ViT (DINOv2-style, the π0 encoder), so the seed's DINOv2 / SigLIP / fused row cannot
   be run as such here; its stand-in is the views it would fuse: third-person, wrist, and both (accepted only where
   both views accept, each at its own operating point).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from irr_jax.benchmarks.nearmiss import score_irr
from irr_jax.benchmarks.sanity import paired_differences
from irr_jax.rewards.bank import ReferenceBank
from irr_jax.rewards.calibration import threshold_calibrated, threshold_positive_only
from irr_jax.rewards.demo_bank import DemoBankConfig, build_demo_bank
from irr_jax.rewards.metrics import acceptance, auc
from irr_jax.stats import wilson_interval

HELDOUT = "heldout_session"  # the pseudo-category of the held-out sitting's demo windows (the operating point's)


@dataclasses.dataclass(frozen=True)
class AblationConfig:
    camera: str = "wrist"  # the default recipe: its view, pooling, window and gates; each variant changes one
    pooling: str = "max"
    window: int = 3  # m of eq. 5 (the last m window frames)
    k: int = 5
    proprio_gate: tuple[str, ...] = ("gripper.width",)
    stillness: bool = True
    sensitivity: float = 0.9  # the operating point: this share of the held-out session's successes accepted
    holdout_sessions: tuple[int, ...] = (4,)

    def validate(self) -> AblationConfig:
        if not 0 < self.sensitivity <= 1:
            raise ValueError(f"sensitivity must be in (0, 1], got {self.sensitivity}")
        if self.window < 1 or self.k < 1:
            raise ValueError(f"window ({self.window}) and k ({self.k}) must be >= 1")
        return self


@dataclasses.dataclass(frozen=True)
class Variant:
    row: str  # the seed's ablation it belongs to
    name: str
    camera: str
    pooling: str
    window: int
    single_reference: bool = False
    eta_rule: str = "operating_point"  # "operating_point" | "positive_only" | "calibrated"


def variants(cfg: AblationConfig, cameras: tuple[str, ...]) -> list[Variant]:
    """The rows' variants around the default recipe; the views row only with both cameras given."""
    d = Variant("default", f"default ({cfg.camera}, {cfg.pooling}, m={cfg.window}, bank)", cfg.camera, cfg.pooling,
                cfg.window)
    out = [d, dataclasses.replace(d, row="reference", name="single reference (bank medoid)", single_reference=True)]
    out += [dataclasses.replace(d, row="features", name=f"{p} pooling", pooling=p)
            for p in ("mean", "max", "grid2x2", "grid4x4") if p != cfg.pooling]
    out += [dataclasses.replace(d, row="persistence", name=f"m = {m}", window=m) for m in (1, 3) if m != cfg.window]
    out += [dataclasses.replace(d, row="threshold", name=f"{r.replace('_', '-')} eta", eta_rule=r)
            for r in ("positive_only", "calibrated")]
    out += [dataclasses.replace(d, row="views", name=f"{c} view", camera=c) for c in cameras if c != cfg.camera]
    return out


def _medoid_bank(bank: ReferenceBank) -> ReferenceBank:
    """The bank cut to one reference per task: the endpoint with the least summed squared distance to the rest."""
    rows, tasks, eps, sess = [], [], [], []
    for g in range(bank.num_tasks):
        n = bank.size(g)
        if not n:
            continue
        z = bank.embeddings[g, :n]
        i = int(np.argmin(((z[:, None] - z[None]) ** 2).sum(-1).sum(1)))
        rows.append(z[i])
        tasks.append(g)
        eps.append(bank.episode_ids[g][i])
        sess.append(bank.session_ids[g][i])
    one = ReferenceBank.from_endpoints(np.stack(rows), np.array(tasks), eps, sess, bank.spec, bank.num_tasks)
    return dataclasses.replace(one, tau=bank.tau, eta=bank.eta, proprio_gate=bank.proprio_gate,
                               stillness=bank.stillness)


def heldout_windows(demos, holdout_sessions) -> dict:
    """The held-out sessions' demo windows as one benchmark-like category (images, p_t, labels, task ids)."""
    from irr_jax.data.window_export import stack_window_states, stack_windows
    from irr_jax.envs import TerminationCause

    rows = [r for r in demos.episodes if int(r.get("session", 0)) in holdout_sessions]
    if not rows:
        raise ValueError(f"{demos.root}: no episode in the held-out sessions {tuple(holdout_sessions)}")
    ids = [r["episode_index"] for r in rows]
    success = np.array([bool(r.get("success")) for r in rows])
    return {"images": stack_windows(demos, ids), "proprio": stack_window_states(demos, ids), "success": success,
            "cause": np.where(success, int(TerminationCause.SUCCESS), int(TerminationCause.FAILURE)).astype(np.int32),
            "task_id": np.array([int(r.get("env_task_id", 0) or 0) for r in rows])}


def _last(windows: dict, m: int) -> dict:
    return {c: {**w, "images": w["images"][:, -m:], "proprio": w["proprio"][:, -m:]} for c, w in windows.items()}


def detector_ablation(views: dict[str, dict], demos: dict, phi, cfg: AblationConfig = AblationConfig()) -> dict:
    """{"config", "variants": [{row, name, eta, categories: {c: acceptance}, heldout_sensitivity, auc, paired}]}.

    views: {camera: {category: windows}} (the same episodes seen by each camera, `read_dataset`); demos: {camera:
    demos of that camera} (the same demonstrations); phi: the frozen encoder (a `VisualPolicy`)."""
    cfg = cfg.validate()
    if cfg.camera not in views or cfg.camera not in demos:
        raise ValueError(f"the default recipe's camera {cfg.camera!r} needs its windows and demos; got windows of "
                         f"{sorted(views)} and demos of {sorted(demos)}")
    cameras = tuple(c for c in views if c in demos)
    held = {c: heldout_windows(demos[c], cfg.holdout_sessions) for c in cameras}  # read once per camera
    banks: dict = {}
    scored: dict = {}  # (camera, pooling, single reference, m) -> (windows, r_T): the threshold rows share default's
    out = []
    decisions: dict = {}  # variant name -> {category: accepted [n]} (the views row's fusion needs them)
    for v in variants(cfg, cameras):
        key = (v.camera, v.pooling)
        if key not in banks:
            bank_cfg = DemoBankConfig(k=cfg.k, pooling=v.pooling, proprio_gate=cfg.proprio_gate,
                                      stillness=cfg.stillness, holdout_sessions=cfg.holdout_sessions)
            banks[key] = build_demo_bank(demos[v.camera], phi, bank_cfg)
        bank, report = banks[key]
        bank = _medoid_bank(bank) if v.single_reference else bank
        known = {c: w for c, w in views[v.camera].items() if np.all(np.isin(w["task_id"], [
            t for t in range(bank.num_tasks) if bank.size(t)]))}  # categories of tasks the bank holds
        how = (v.camera, v.pooling, v.single_reference, v.window)
        if how not in scored:
            windows = _last({**known, HELDOUT: held[v.camera]}, v.window)
            scores: dict = {}
            score_irr(windows, phi, {"v": bank}, k=1 if v.single_reference else cfg.k, scores_out=scores)
            scored[how] = windows, {c: s[0] for c, s in scores["v"].items()}
        windows, r = scored[how]
        eta, judged = _etas(v, bank, windows, r, list(known), cfg.sensitivity)
        accepted = {c: r[c] >= eta[np.asarray(windows[c]["task_id"])] for c in windows}
        decisions[v.name] = accepted
        out.append(_row(v, eta, windows, r, accepted, judged, report))
    if len(views) > 1 and len(demos) > 1:  # the fusion of the views: both must accept, each at its own eta
        names = [v.name for v in variants(cfg, tuple(views)) if v.row in ("default", "views")]
        fused = {c: np.logical_and.reduce([decisions[n][c] for n in names]) for c in decisions[names[0]]}
        first = views[cfg.camera]
        windows = {**{c: first[c] for c in fused if c != HELDOUT}, HELDOUT: held[cfg.camera]}
        ones = {c: np.ones(len(w["success"]), bool) for c, w in windows.items()}
        out.append(_row(Variant("views", "both views (each must accept)", "+".join(views), "-", cfg.window),
                        np.array([np.nan]), windows, None, fused, ones, None))
    return {"config": dataclasses.asdict(cfg), "variants": out}


def _etas(v: Variant, bank: ReferenceBank, windows: dict, r: dict, bench: list[str], sensitivity: float):
    """(eta per task [T], the windows each rate counts {category: bool [n]}) of the variant's threshold rule. The
    operating point: per task, the eta accepting `sensitivity` of its held-out-sitting successes; positive-only: the
    bank's own (leave one session out, no label); calibrated: `threshold_calibrated` on every other window of each
    category (labelled). The last two are judged on the other windows, and so is nothing else."""
    eta = np.full(bank.num_tasks, np.inf)
    judged = {c: np.ones(len(w["success"]), bool) for c, w in windows.items()}
    held = windows[HELDOUT]
    if v.eta_rule != "operating_point":
        judged = {c: np.arange(len(w["success"])) % 2 == 1 for c, w in windows.items()}
    for g in range(bank.num_tasks):
        if not bank.size(g):
            continue
        if v.eta_rule == "positive_only":
            eta[g] = bank.eta[g]
        elif v.eta_rule == "calibrated":
            pick = [(r[c][~judged[c] & (windows[c]["task_id"] == g)],
                     np.asarray(windows[c]["success"], bool)[~judged[c] & (windows[c]["task_id"] == g)])
                    for c in bench]
            rs, ys = np.concatenate([p[0] for p in pick]), np.concatenate([p[1] for p in pick])
            if ys.any():
                eta[g] = threshold_calibrated(rs, ys, sensitivity).eta
        elif (ok := np.asarray(held["success"], bool) & (held["task_id"] == g)).any():
            eta[g] = threshold_positive_only(r[HELDOUT][ok], sensitivity).eta  # the held-out sitting's
    return eta, judged


def _row(v: Variant, eta: np.ndarray, windows: dict, r: dict | None, accepted: dict, judged: dict, report) -> dict:
    cats = {}
    for c, w in windows.items():
        sel = judged[c]
        y = np.asarray(w["success"], bool)[sel]
        cats[c] = acceptance(np.asarray(accepted[c])[sel], y)
        cats[c]["failures"], cats[c]["successes"] = int((~y).sum()), int(y.sum())
    row = {"row": v.row, "name": v.name, "camera": v.camera, "pooling": v.pooling, "window": v.window,
           "single_reference": v.single_reference, "eta_rule": v.eta_rule,
           "eta": [float(e) for e in np.atleast_1d(eta)], "categories": cats}
    if r is not None:
        bench = [c for c in windows if c != HELDOUT]
        rr = np.concatenate([r[c] for c in bench])
        yy = np.concatenate([np.asarray(windows[c]["success"], bool) for c in bench])
        row["auc"] = float(auc(rr, yy)) if 0 < yy.sum() < len(yy) else None
        row["paired"] = paired_differences(windows, r, accepted)
    if report is not None:
        row["bank_eta_positive_only"] = {g: t["eta"] for g, t in report["tasks"].items()}
    return row


def worst_failure_fpr(row: dict) -> tuple[str, float, tuple[float, float]]:
    """(category, FPR, Wilson 95 %) of the variant's worst failure category (its highest FPR)."""
    worst = max(((c, a) for c, a in row["categories"].items() if a["failures"] and c != HELDOUT),
                key=lambda ca: ca[1]["fpr"])
    c, a = worst
    k = int(round(a["fpr"] * a["failures"]))
    return c, a["fpr"], wilson_interval(k, a["failures"])


def write_ablation(result: dict, out, command: str = "") -> dict:
    """OUT/ablation.json, OUT/ablation.md (one line per variant: eta, sensitivities, FPR per failure category with
    Wilson intervals, the absent control, AUC) and OUT/ablation.png (FPR per variant and failure category)."""
    import json
    import pathlib

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = result["variants"]
    fails = [c for c, a in rows[0]["categories"].items() if a["failures"] and c != HELDOUT]
    succ = [c for c, a in rows[0]["categories"].items() if a["successes"] and c != HELDOUT]
    cell = lambda a, key, n: f"{round(a[key] * a[n])}/{a[n]}" if a[n] else "—"  # noqa: E731
    head = (["row", "variant", "eta", "held-out sitting: successes accepted"] + [f"{c}: successes" for c in succ]
            + [f"{c}: failures accepted" for c in fails] + ["absent: paired r_T drop (moves?)", "AUC"])
    lines = ["# IRR's detector: the seed's ablations at one operating point", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += ["Every variant's eta accepts 90 % of the held-out sitting's successful demo windows, except the "
              "threshold row's (its own rule; both judged on every other window). Cells: accepted / windows.", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cats = row["categories"]
        absent = row.get("paired", {}).get("absent")
        drop = f"{absent['median']:+.3f} ({'yes' if absent['moves_with_object'] else 'no'})" if absent else "—"
        auc_s = f"{row['auc']:.3f}" if row.get("auc") is not None else "—"
        eta_s = " / ".join(f"{e:.3f}" for e in row["eta"] if np.isfinite(e)) or "—"
        lines.append("| " + " | ".join([row["row"], row["name"], eta_s, cell(cats[HELDOUT], "sensitivity", "successes")]
                                       + [cell(cats[c], "sensitivity", "successes") for c in succ]
                                       + [cell(cats[c], "fpr", "failures") for c in fails] + [drop, auc_s]) + " |")
    fpr = np.array([[r["categories"][c]["fpr"] for c in fails] for r in rows], float)
    fig, ax = plt.subplots(figsize=(1.0 + 0.75 * len(fails), 0.9 + 0.42 * len(rows)))
    im = ax.imshow(fpr, cmap="Reds", vmin=0, vmax=1, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(fails)):
            ax.text(j, i, f"{100 * fpr[i, j]:.0f}", ha="center", va="center", fontsize=7,
                    color="white" if fpr[i, j] > 0.5 else "black")
    ax.set_xticks(range(len(fails)), [c.replace("_", " ") for c in fails], rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(rows)), [r["name"] if r["row"] == "default" else f"{r['row']}: {r['name']}"
                                     for r in rows], fontsize=7)
    ax.set_title("FPR (%) per failure category at 90 % held-out-sitting sensitivity", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    fig.savefig(out / "ablation.png", dpi=100)
    plt.close(fig)
    lines += ["", "![FPR per variant and category](ablation.png)", ""]
    (out / "ablation.md").write_text("\n".join(lines))
    (out / "ablation.json").write_text(json.dumps(result, indent=1, default=float))
    return {"markdown": str(out / "ablation.md"), "figure": str(out / "ablation.png"),
            "json": str(out / "ablation.json")}
