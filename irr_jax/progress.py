"""One progress-bar helper for the commands that run for more than a few seconds (tqdm on standard error)."""

from __future__ import annotations

import sys
from collections.abc import Callable


def progress_bar(total: int, unit: str, enabled: bool = True, initial: int = 0) -> Callable[[int | None], None]:
    """A callable: `bar(k)` advances by k, `bar(None)` closes. Disabled: does nothing (tests, JSON-only runs)."""
    if not enabled:
        return lambda k: None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit=unit, file=sys.stderr)
    return lambda k: bar.close() if k is None else bar.update(k)
