"""Import `mujoco.mjx` without its import-time prints on standard output.

MJX's optional Warp backend prints "Failed to import warp: ..." with `print()` when Warp is not installed, which
would corrupt the JSON that the project's commands write to standard output. The first import of MJX happens here,
with standard output captured; the message is kept (`WARP_IMPORT_MESSAGE`) and raised as a clear error only when a
config asks for `mjx_impl="warp"` (`require_warp`). Later `from mujoco import mjx` statements are silent: the module
is cached.
"""

from __future__ import annotations

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()) as _captured:
    from mujoco import mjx  # noqa: F401  (the import whose prints are captured)

WARP_IMPORT_MESSAGE: str = _captured.getvalue().strip()


def require_warp() -> None:
    """Raise ImportError naming the cause when MuJoCo Warp could not be imported."""
    if WARP_IMPORT_MESSAGE:
        raise ImportError(f"mjx_impl='warp' needs MuJoCo Warp (pip install mujoco-warp); importing it said: "
                          f"{WARP_IMPORT_MESSAGE}")


__all__ = ["WARP_IMPORT_MESSAGE", "mjx", "require_warp"]
