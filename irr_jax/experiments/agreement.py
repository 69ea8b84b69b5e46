"""How well IRR's y-hat (eq. 6) agrees with verified success on a base policy's own attempts, as JSON.

    irr-jax calibrate --policy runs/pi0/policy --bank runs/banks/pi0 --split validation
    irr-jax calibrate ... --sampled 200 --seed 1     # 200 freshly sampled training layouts
    irr-jax calibrate ... --sampled 200 --seed 1 --calibrate runs/banks/pi0_g4_cal   # calibrated eta
    irr-jax calibrate ... --base visual --base-checkpoint assets/policies/visual_pi0_dagger   # pi_0's own attempts
    irr-jax calibrate ... --residual runs/rq2v_zt/irr-decision-gate_s1/ckpt   # a trained combined controller's

--residual CKPT labels the attempts of a trained combined controller instead (its selected, best-so-far checkpoint,
over the base the checkpoint names; `irr-jax eval`'s loader): on the same layouts and seed as its base's, IRR's FPR
there says whether the residual learned to be accepted by IRR without succeeding (reward hacking), and the gallery
shows those attempts.

Rolls the base out on the layouts (one compiled loop; the scripted imperfect base, or with --base visual an imitation-
trained pi_0 acting from its rendered views: calibrate on the attempts of the base the residual will correct), renders
the m window frames of each attempt afterwards (`irr_jax.benchmarks.windows`), embeds them with phi (the visual
policy's frozen encoder), and scores it with the learner's own IRR reward (`irr_bank_reward`: eq. 5 against the bank
with its tau, 0 for an aborted attempt); y-hat = r_T >= the bank's eta. Prints AUC, sensitivity and FPR at
eta, the reward by termination cause, and the time. Tune on validation layouts, never on the evaluation ones.
--calibrate OUT: the calibrated variant (paper section 4.3): eta chosen on these labelled attempts
(`threshold_calibrated`: the highest eta that keeps --target-sensitivity), written as a copy of the bank with that
eta (OUT.safetensors, OUT.json) and OUT.report.json recording the rule and the number of labels it used.
--eta-rule unsupervised: the same copy, with eta from these attempts' scores alone (`threshold_unsupervised`: Otsu's
split of the scored attempts; 0 labels, a rule beyond the paper's). The attempts' verified outcomes still give its
sensitivity and FPR in the report, measured after the choice, never used by it: judge it on other layouts.
--gallery PNG: the disagreements as images, the last window frame of each (up to --gallery-max each): verified
successes that y-hat rejects (false negatives) and failures it accepts (false positives), each titled with its
r_T and termination cause; the same attempts' indices in the JSON (`disagreements`).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from irr_jax.benchmarks import render_windows, rollout_windows
from irr_jax.envs import TerminationCause, make
from irr_jax.envs.assets import load_layouts
from irr_jax.envs.config import NUM_TASK_IDS
from irr_jax.envs.layouts import sample_layout
from irr_jax.experiments.reward_preparation import read_bank_report
from irr_jax.policies.base_choice import load_base, merge_env_overrides
from irr_jax.policies.visual import VisualPolicy
from irr_jax.rewards import ReferenceBank
from irr_jax.rewards.calibration import threshold_calibrated, threshold_unsupervised
from irr_jax.rewards.demo_bank import bank_camera
from irr_jax.rewards.metrics import acceptance, auc
from irr_jax.rewards.terminal import irr_bank_reward


def write_gallery(path, last_frames: np.ndarray, r: np.ndarray, cause: np.ndarray, disagreements: dict,
                  per_kind: int) -> str:
    """A PNG of the disagreements' last window frames, one row of up to `per_kind` per kind, titled r_T and cause."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [(k, disagreements[k][:per_kind]) for k in ("false_negatives", "false_positives")]
    cols = max(1, max(len(v) for _, v in kinds))
    fig, axes = plt.subplots(2, cols, figsize=(1.6 * cols, 4.0), squeeze=False)
    for row, (kind, idx) in enumerate(kinds):
        for c in range(cols):
            ax = axes[row, c]
            ax.axis("off")
            if c < len(idx):
                i = idx[c]
                ax.imshow(last_frames[i])
                ax.set_title(f"#{i} r={r[i]:.2f}\n{TerminationCause(int(cause[i])).name.lower()}", fontsize=7)
        axes[row, 0].text(-0.1, 0.5, kind.replace("_", " ") + f" ({len(disagreements[kind])})", rotation=90,
                          transform=axes[row, 0].transAxes, ha="right", va="center", fontsize=8)
    fig.tight_layout()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def agreement(args) -> dict:
    """The command's work from its parsed flags (`irr-jax calibrate --help`): the summary, also written to
    args.out, and with args.calibrate the bank with the eta those attempts choose."""
    if args.eta_rule != "calibrated" and not args.calibrate:
        raise ValueError(f"--eta-rule {args.eta_rule} chooses the eta that --calibrate OUT writes: give --calibrate")
    if args.gallery and args.gallery_max < 1:
        raise ValueError(f"--gallery-max must be >= 1, got {args.gallery_max}")
    if args.residual and (args.base_checkpoint or args.base != "imperfect"):
        raise ValueError("--residual: the base is the one its checkpoint names; drop --base and --base-checkpoint")
    t0 = time.perf_counter()
    trained = None
    if args.residual:  # the selected (best-so-far) residual with its base: `irr-jax eval`'s loader
        from irr_jax.agents.trained import load_trained_residual

        trained = load_trained_residual(args.residual, best=True)
    base = trained.base if trained else load_base(args.base, args.base_checkpoint)  # refuses a checkpoint for imperfect
    phi = VisualPolicy.load(args.policy)
    bank = ReferenceBank.load(args.bank)
    reward = irr_bank_reward(phi, bank, k=args.k, pooling=args.pooling)  # the learner's
    env = make("cube_to_container", **merge_env_overrides(
        base.env_overrides, {"camera": True, "render_size": phi.config.image_size}, "phi's window frames"))
    residual = {}
    if trained is not None:  # the same residual on this env (the window camera added): eval's combined controller,
        from irr_jax.agents.sac import ResidualSAC  # with the config and z_t embedding the loader checked and built

        sac = ResidualSAC(env, base.policy, trained.sac.c, embed=trained.sac.embed)
        residual = {"residual": sac.residual_apply, "residual_params": trained.params}
    key = jax.random.PRNGKey(args.seed)
    if args.sampled:
        layouts = jax.vmap(lambda k: sample_layout(k, env.config))(jax.random.split(key, args.sampled))
    else:
        layouts = jnp.asarray(load_layouts("cube_to_container", args.split))
    res = rollout_windows(env, base.policy, layouts, jax.random.fold_in(key, 1), **residual)
    # the windows as the bank's camera sees them: the wrist view's from the same episodes' states, rendered by an env
    # of the same cell whose camera is that one (physics and labels are the rollout's own)
    camera = bank_camera(read_bank_report(args.bank), args.bank)
    view = env if camera == env.config.render_camera else make(
        "cube_to_container", camera=True, render_size=phi.config.image_size, render_camera=camera)
    images = render_windows(view, res)
    t_roll = time.perf_counter() - t0
    n, m = images.shape[:2]
    cause = np.asarray(res.cause)
    task = jnp.broadcast_to(jax.nn.one_hot(0, NUM_TASK_IDS), (n, m, NUM_TASK_IDS))  # cube_to_container
    # p_t of the window frames (a gated bank reads it): the arm is held still over the window, so the final one
    final_p = jax.vmap(env.policy_obs)(res.final_state)["proprio"]
    proprio = jnp.broadcast_to(final_p[:, None], (n, m, final_p.shape[-1]))
    obs = {"image": jnp.asarray(images), "task": task, "proprio": proprio}
    records = jax.jit(jax.vmap(jax.vmap(reward.frame)))(obs)
    r = np.asarray(jax.jit(jax.vmap(reward.window))(records, jnp.ones((n, m), bool), jnp.asarray(cause)))
    y = np.asarray(res.success)
    eta = reward.eta
    out = {"base_policy": base.record, "camera": camera,
           "controller": f"combined controller ({args.residual}, best)" if trained else "base policy",
           "layouts": f"{args.sampled} sampled (seed {args.seed})" if args.sampled else args.split, "episodes": n,
           "successes": int(y.sum()), "auc": float(auc(jnp.asarray(r), jnp.asarray(y))) if 0 < y.sum() < n else None,
           "eta": eta, "k": args.k, "pooling": bank.spec.pooling,
           "reward_median_success": float(np.median(r[y])) if y.any() else None,
           "reward_median_failure": float(np.median(r[~y])) if (~y).any() else None,
           "rollout_render_s": t_roll, "total_s": time.perf_counter() - t0}
    if eta is not None:
        acc = r >= eta
        rates = acceptance(acc, y)
        out.update({k: rates[k] for k in ("sensitivity", "fpr", "fpr_wilson95")})
        out["disagreements"] = {"false_negatives": np.flatnonzero(y & ~acc).tolist(),
                                "false_positives": np.flatnonzero(~y & acc).tolist()}
        if args.gallery:
            out["gallery"] = write_gallery(args.gallery, images[:, -1], r, cause, out["disagreements"],
                                           args.gallery_max)
    out["by_cause"] = {TerminationCause(c).name.lower(): {"n": int((cause == c).sum()),
                                                          "reward_median": float(np.median(r[cause == c])),
                                                          "accepted": int((r[cause == c] >= (eta or 1.0)).sum())}
                       for c in np.unique(cause)}
    if args.calibrate:
        if args.eta_rule == "unsupervised":  # no label: the outcomes below only measure it
            th = threshold_unsupervised(r)
            rates = acceptance(r >= th.eta, y)
            sens = rates["sensitivity"]
            th = dataclasses.replace(th, sensitivity=float("nan") if sens is None else sens,
                                     false_positive_rate=rates["fpr"])
        else:
            th = threshold_calibrated(r, y, args.target_sensitivity)
        if bank.num_tasks > 1 and bank.eta is None:
            raise ValueError("--calibrate: these attempts are task 0's; the bank's other tasks have no eta to keep")
        etas = list(bank.eta or [th.eta])
        etas[0] = th.eta  # cube_to_container's; any other task keeps its own
        bank.with_eta(etas).save(args.calibrate)
        out["calibrated"] = {"eta": th.eta, "rule": th.rule, "labels_used": th.labels_used,
                             "sensitivity": th.sensitivity, "fpr": th.false_positive_rate, "bank": args.calibrate,
                             "from_bank": args.bank, "layouts": out["layouts"], "base_policy": base.record}
        with open(f"{args.calibrate}.report.json", "w") as f:
            json.dump(out, f, indent=2)
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return out
