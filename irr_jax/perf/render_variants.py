"""The renderer's two pass structures side by side on one device: geoms in lax.fori_loops (the default, which a
CPU needs) and unrolled (one fused kernel per pass, which may suit a GPU). Prints JSON; same workload as
bench_render.py.

    irr-jax bench render-variants --envs 4096 --sizes 64,224
"""

from __future__ import annotations



