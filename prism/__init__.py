"""PRISM: a NumPy/Numba discrete element engine for angular rock particles and wire structures.

SI units throughout (m, kg, s, N, Pa). Quaternions are (w, x, y, z), body → space.

Importing the package chooses Numba's threading layer (:mod:`prism.runtime`), discards cached
kernels compiled from other sources (:mod:`prism.kernel_cache`) and shortens the compilation of
PRISM's inlined kernels (:mod:`prism.numba_inlining`), all before any kernel runs.
"""
__version__ = "0.1.0"

from .runtime import choose_threading_layer as _choose_threading_layer
from .kernel_cache import discard_stale_kernels as _discard_stale_kernels
from .numba_inlining import install as _install_inlining_fix

_choose_threading_layer()
_discard_stale_kernels()
_install_inlining_fix()
