"""`irr-jax bank`: the command line of `irr_jax.rewards.demo_bank`, the library that does the work: eq. 2's reference
bank from demonstration endpoints, embedded by phi, with tau and a positive-only eta."""

from __future__ import annotations

import argparse
import sys

from irr_jax.rewards.demo_bank import ETA_RULES, DemoBankConfig, build_demo_bank, save_demo_bank

DESCRIPTION = (  # the library's own summary: what --help says first
    "Eq. 2's reference bank from demonstration endpoints, embedded by phi, with tau and a positive-only "
    'eta.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import int_list, name_list, run_json

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--data", required=True, action="append", help="demo dataset directory (the project's LeRobot "
                    "layout) or a window export (irr-jax windows); repeat to pool sources (e.g. two tasks' demos)")
    ap.add_argument("--policy", required=True, help="a visual policy directory: its frozen encoder is phi")
    ap.add_argument("--out", required=True, help="bank path (writes OUT.safetensors, OUT.json, OUT.report.json)")
    ap.add_argument("--k", type=int, default=DemoBankConfig.k, help="neighbours of eq. 3")
    ap.add_argument("--acceptance", type=float, default=DemoBankConfig.acceptance,
                    help="fraction of held-out successes the positive-only eta accepts (eq. 6)")
    ap.add_argument("--holdout-sessions", default="4", help="comma-separated sessions that choose eta")
    ap.add_argument("--pooling", default=DemoBankConfig.pooling,
                    help="eq. 1's pooling of phi's tokens (mean, max, grid2x2, grid4x4, ...)")
    ap.add_argument("--tau-quantile", type=float, default=DemoBankConfig.tau_quantile,
                    help="the leave-one-out distance quantile that scores 0.5 (eq. 4)")
    ap.add_argument("--tau-leave-out", choices=("session", "episode"), default=DemoBankConfig.tau_leave_out,
                    help="leave each entry's session out (default) or only the entry itself")
    ap.add_argument("--eta-leave-out", choices=ETA_RULES, default=DemoBankConfig.eta_leave_out,
                    help="positive-only eta from: session (default): each bank session's successes against the bank "
                         "without that session (the held-out sessions then test it); holdout: the held-out sessions' "
                         "successes; episode: the bank's own successes, each without its own endpoint")
    ap.add_argument("--proprio-gate", default="", help="comma-separated p_t dimensions (e.g. gripper.width) whose "
                    "range over the successful bank windows gates eq. 5 (q_T = 0 outside); default: none")
    ap.add_argument("--proprio-margin", type=float, default=DemoBankConfig.proprio_margin,
                    help="widening of the gate's range on both sides, in the dimensions' units (m, rad)")
    ap.add_argument("--stillness", action="store_true", help="also gate eq. 5 on stillness: q_T = 0 for a window "
                    "whose frames move in phi more than the successful bank windows' do (irr_jax.rewards.stillness)")
    ap.add_argument("--stillness-margin", type=float, default=DemoBankConfig.stillness_margin,
                    help="added to the bank windows' largest motion (phi's embedding distance)")
    ap.add_argument("--overwrite", action="store_true", help="replace a bank already at OUT")
    args = parse_args(ap, argv, "bank")

    def run() -> dict:
        import pathlib

        from irr_jax.cli.run_folder import guard_files

        out = pathlib.Path(args.out)
        guard_files([out.with_suffix(".safetensors"), out.with_suffix(".json"), f"{out}.report.json"],
                    args.overwrite, "a bank")  # before phi or the demos load
        from irr_jax.data.window_export import load_demos
        from irr_jax.policies.visual import VisualPolicy

        cfg = DemoBankConfig(k=args.k, acceptance=args.acceptance, pooling=args.pooling,
                             tau_quantile=args.tau_quantile, tau_leave_out=args.tau_leave_out,
                             eta_leave_out=args.eta_leave_out, proprio_margin=args.proprio_margin,
                             stillness=args.stillness, stillness_margin=args.stillness_margin,
                             proprio_gate=name_list(args.proprio_gate),
                             holdout_sessions=int_list(args.holdout_sessions, "--holdout-sessions", nonempty=True))
        from irr_jax.data.concat import ConcatDemos

        sources = [load_demos(d) for d in args.data]
        demos = sources[0] if len(sources) == 1 else ConcatDemos(sources)
        bank, report = build_demo_bank(demos, VisualPolicy.load(args.policy), cfg)
        report["policy"], report["data"] = str(args.policy), args.data[0] if len(args.data) == 1 else args.data
        save_demo_bank(bank, report, args.out)
        return report

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
