"""PRISM: a NumPy/Numba discrete element engine for angular rock particles and wire structures.

SI units throughout (m, kg, s, N, Pa). Quaternions are (w, x, y, z), body → space.

Importing the package chooses Numba's threading layer (:mod:`prism.runtime`) and discards cached
kernels compiled from other sources (:mod:`prism.kernel_cache`), both before any kernel runs.
"""
__version__ = "0.1.0"

from .runtime import choose_threading_layer as _choose_threading_layer
from .kernel_cache import discard_stale_kernels as _discard_stale_kernels

_choose_threading_layer()
_discard_stale_kernels()
