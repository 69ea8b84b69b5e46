"""The renderer's two pass structures side by side on one device: geoms in lax.fori_loops (the default, which a

A wrapper of `irr_jax.perf.render_variants` (`irr-jax bench render-variants`, same flags)."""

import sys

from irr_jax.perf.render_variants import main

if __name__ == "__main__":
    sys.exit(main())
