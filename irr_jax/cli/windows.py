"""`irr-jax windows`: the command line of `irr_jax.data.window_export`, the library that does the work: the demos'
observation windows alone: everything a reference bank needs (eq. 2), small enough to ship."""

from __future__ import annotations

import argparse
import sys

from irr_jax.data.window_export import export_windows
from irr_jax.envs.config import CAMERAS

DESCRIPTION = (  # the library's own summary: what --help says first
    "The demos' observation windows alone: everything a reference bank needs (eq. 2), small enough to "
    'ship.')


def main(argv: list[str] | None = None) -> int:
    from irr_jax.cli.run_record import parse_args
    from irr_jax.cli_support import run_json

    ap = argparse.ArgumentParser(description=DESCRIPTION)
    ap.add_argument("--data", required=True, help="demo dataset directory (the project's LeRobot layout)")
    ap.add_argument("--out", required=True, help="export path: writes OUT.npz and OUT.json")
    ap.add_argument("--camera", choices=CAMERAS, help="the camera whose frames to export, of a dataset that recorded "
                    "several (irr-jax demos --camera both); default: the dataset's first")
    ap.add_argument("--overwrite", action="store_true", help="replace a window export already at OUT")
    args = parse_args(ap, argv, "windows")

    def run() -> dict:
        from irr_jax.cli.run_folder import guard_files
        from irr_jax.data.window_export import _paths

        guard_files(_paths(args.out), args.overwrite, "a window export")
        from irr_jax.data.dataset import DemoDataset
        from irr_jax.data.lerobot_format import camera_key

        return export_windows(DemoDataset(args.data, camera=camera_key(args.camera) if args.camera else None),
                              args.out)

    return run_json(run)


if __name__ == "__main__":
    sys.exit(main())
