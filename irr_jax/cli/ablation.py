"""`irr-jax ablation`: the seed's ablations of IRR's detector on near-miss benchmark datasets (one per camera).

    irr-jax ablation --from data/nm_third --from data/nm_wrist --demos third_person=data/w_third \\
        --demos wrist=data/w_wrist,data/w_t2_wrist --policy assets/policies/visual_pi0_dagger --out runs/ablation

The library is `irr_jax.benchmarks.detector_ablation` (what each row changes and how it is judged); this module
only reads the flags and the files, and writes OUT/ablation.{json,md,png}.
"""

from __future__ import annotations

import argparse
import sys

from irr_jax.benchmarks.detector_ablation import AblationConfig
from irr_jax.envs.config import CAMERAS


def _demos(spec: str):
    """CAMERA=PATH[,PATH...] -> (camera, demos): several sources (e.g. two tasks' windows) pooled."""
    from irr_jax.data.concat import ConcatDemos
    from irr_jax.data.window_export import load_demos

    camera, _, paths = spec.partition("=")
    if camera not in CAMERAS or not paths:
        raise ValueError(f"--demos must be CAMERA=PATH[,PATH] with CAMERA one of {CAMERAS}, got {spec!r}")
    sources = [load_demos(p) for p in paths.split(",") if p]
    return camera, sources[0] if len(sources) == 1 else ConcatDemos(sources)


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_folder import OVERWRITE_HELP, refused_output
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import name_list, run_json

    d = AblationConfig()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="sources", action="append", required=True, help="a benchmark dataset written by "
                    "irr-jax nearmiss (repeat: one per camera, the same episodes)")
    ap.add_argument("--demos", action="append", required=True, metavar="CAMERA=PATH[,PATH]",
                    help="the demos of one camera whose endpoints form the banks (repeat per camera)")
    ap.add_argument("--policy", required=True, help="the visual policy whose frozen encoder is phi")
    ap.add_argument("--out", required=True, help="directory for ablation.json, ablation.md and ablation.png")
    ap.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    ap.add_argument("--camera", choices=CAMERAS, default=d.camera,
                    help="the default recipe's view (default: %(default)s)")
    ap.add_argument("--pooling", default=d.pooling, help="the default recipe's pooling (default: %(default)s)")
    ap.add_argument("--window", type=int, default=d.window,
                    help="the default recipe's m, frames (default: %(default)s)")
    ap.add_argument("--k", type=int, default=d.k, help="neighbours of eq. 3 (default: %(default)s)")
    ap.add_argument("--proprio-gate", default=",".join(d.proprio_gate), help="gated p_t dimensions, or none "
                    "(default: %(default)s)")
    ap.add_argument("--no-stillness", action="store_true", help="without the stillness gate")
    ap.add_argument("--sensitivity", type=float, default=d.sensitivity, help="the operating point: share of the "
                    "held-out sitting's successful demo windows accepted (default: %(default)s)")
    args = parse_args(ap, argv, "ablation")
    if refused_output(args.out, args.overwrite, "dir", "an ablation"):  # before the datasets, demos or phi load
        return 2

    def run() -> dict:
        from irr_jax.benchmarks.detector_ablation import detector_ablation, write_ablation
        from irr_jax.benchmarks.nearmiss import dataset_camera, read_dataset
        from irr_jax.policies.visual import VisualPolicy

        cfg = AblationConfig(camera=args.camera, pooling=args.pooling, window=args.window, k=args.k,
                             proprio_gate=name_list(args.proprio_gate), stillness=not args.no_stillness,
                             sensitivity=args.sensitivity).validate()
        views = {}
        for src in args.sources:
            cam = dataset_camera(src)
            if cam in views:
                raise ValueError(f"two --from datasets were rendered by the {cam} camera; give one per camera")
            views[cam] = read_dataset(src)
        demos = dict(_demos(s) for s in args.demos)
        result = detector_ablation(views, demos, VisualPolicy.load(args.policy), cfg)
        command = "irr-jax ablation " + " ".join(sys.argv[1:] if argv is None else argv)
        files = write_ablation(result, args.out, command=command)
        return {"files": files, "variants": {r["name"]: {"worst_fpr": max(
            (a["fpr"] for c, a in r["categories"].items() if a["failures"] and a["fpr"] is not None and
             c != "heldout_session"), default=None)} for r in result["variants"]}}

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
