"""Shared tail of the benchmark scripts: print the JSON report and optionally write it to a file."""

from __future__ import annotations

import json


def emit(report: dict, out: str | None) -> None:
    text = json.dumps(report, indent=2)
    print(text)
    if out:
        with open(out, "w") as f:
            f.write(text + "\n")
