"""Spread wheels over folders of at most --max-mb each, for a device that takes little per call.

    python scripts/split_wheels.py --max-mb 28 --out .whl_p .whl/*.whl .whl_arrow/*.whl .whl_av/*.whl

writes .whl_p1, .whl_p2, ...: whole wheels where they fit, and a wheel past the room left in a folder cut into
NAME.whl.part-K-of-N pieces with NAME.whl.sha256 beside the first. Carry one folder per call to a machine that
keeps its ignored files between calls; scripts/gpu_session.sh joins a wheel once all its parts are there, checks
its sha256 and installs it into .site. Prints the folders and their sizes as JSON.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import shutil
import sys


def plan(sizes: dict[str, int], room: int) -> list[list[tuple[str, int, int]]]:
    """Folders of (wheel, start byte, length) pieces, filled in order, none over `room` bytes."""
    folders, current, left = [], [], room
    for name, size in sizes.items():
        start = 0
        while start < size:
            if left == 0:
                folders.append(current)
                current, left = [], room
            take = min(size - start, left)
            current.append((name, start, take))
            start += take
            left -= take
    if current:
        folders.append(current)
    return folders


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("wheels", nargs="+")
    ap.add_argument("--max-mb", type=float, required=True, help="MiB per folder")
    ap.add_argument("--out", default=".whl_p", help="folder prefix: PREFIX1, PREFIX2, ...")
    args = ap.parse_args(argv)
    paths = [pathlib.Path(w) for w in args.wheels]
    bad = [str(p) for p in paths if not (p.is_file() and p.name.endswith(".whl"))]
    if bad or args.max_mb <= 0:
        print(f"error: wheel files (.whl) and --max-mb > 0 expected, got {bad or args.max_mb}", file=sys.stderr)
        return 2
    if len({p.name for p in paths}) != len(paths):
        print("error: two wheels share a name", file=sys.stderr)
        return 2
    by_name = {p.name: p for p in paths}
    folders = plan({p.name: p.stat().st_size for p in paths}, int(args.max_mb * 2**20))
    counts = {n: sum(1 for f in folders for piece in f if piece[0] == n) for n in by_name}
    seen = dict.fromkeys(by_name, 0)
    report = []
    for i, pieces in enumerate(folders, 1):
        d = pathlib.Path(f"{args.out}{i}")
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
        for name, start, length in pieces:
            src = by_name[name]
            if counts[name] == 1:
                shutil.copyfile(src, d / name)
                continue
            seen[name] += 1
            with open(src, "rb") as f:
                f.seek(start)
                (d / f"{name}.part-{seen[name]}-of-{counts[name]}").write_bytes(f.read(length))
            if seen[name] == 1:
                digest = hashlib.sha256(src.read_bytes()).hexdigest()
                (d / f"{name}.sha256").write_text(f"{digest}  {name}\n")
        report.append({"folder": str(d), "bytes": sum(p.stat().st_size for p in d.iterdir())})
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
