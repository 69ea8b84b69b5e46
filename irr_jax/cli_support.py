"""What every command line of the project shares: JSON on standard output, a one-line error and exit 2 on bad
input (missing files, refused configs), nothing else on standard output."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable

BAD_INPUT = (ValueError, FileNotFoundError, FileExistsError, KeyError)


def run_json(thunk: Callable[[], dict]) -> int:
    """Call `thunk`; print its dict as JSON and return 0, or print `error: ...` on stderr and return 2."""
    try:
        summary = thunk()
    except BAD_INPUT as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0
