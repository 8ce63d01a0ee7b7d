"""A compile-time fix for Numba's IR inliner, applied to PRISM's own functions only.

PRISM's kernels are built from named passes and helpers inlined with ``inline="always"`` (a call
boundary inside the contact loop costs time at every candidate). Numba's inliner
(``numba.core.inline_closurecall.InlineWorker.inline_ir``) copies the callee's IR block by block,
each block with a fresh ``copy.deepcopy`` memo; every variable of a block refers to the function's
scope, so each block copy copies the whole scope with every variable of the function again, twice
per call site (numba/numba#8989, open in Numba 0.68). The cost is the callee's blocks times its
variables: quadratic in its size, and PRISM's geometry pass, which holds the whole narrowphase,
is large. Without this fix the collision scene's cold first run takes about a quarter longer to
compile (``tools/compile_time.py``; docs/performance.md, "Compile time").

:func:`install` makes those block copies of a PRISM function share one memo per copy of the
function, so the scope and each variable are copied once per copy, as they are shared in the IR
being copied. The IR that results is the same (the same statements, variables and scope contents;
the blocks of the copy share one scope object, as those of the original do), and so is the
compiled code: ``tests/test_numba_inlining.py`` compares the machine code of an inlining kernel
compiled with and without it, ``tools/compile_time.py --against`` that of every kernel a scene
compiles. Functions defined outside the ``prism`` package are copied by
Numba's own code, unchanged. Setting ``PRISM_NUMBA_INLINE_COPY=numba`` in the environment before
importing ``prism`` leaves Numba's copying alone everywhere. If Numba's inliner no longer has the
shape this fix expects (its module's ``copy`` and ``InlineWorker.inline_ir``), nothing is changed.
"""
from __future__ import annotations

import copy
import functools
import os
from pathlib import Path

from numba.core import ir

__all__ = ["install", "uninstall", "status", "DISABLE_ENV"]

#: environment variable: ``numba`` leaves Numba's own IR copying in place for every function
DISABLE_ENV = "PRISM_NUMBA_INLINE_COPY"
_PACKAGE = str(Path(__file__).resolve().parent)
_state = {"installed": False, "reason": "not installed yet", "roots": (_PACKAGE + os.sep,)}


class _SharedMemoCopy:
    """Stands in for the ``copy`` module inside Numba's inliner: a deep copy of a block of one of the
    functions under ``roots`` shares its memo with the other blocks of the same scope copied during the
    same ``inline_ir`` call; everything else goes to :mod:`copy` as before."""

    def __init__(self):
        self.memos = {}

    def deepcopy(self, x, memo=None):
        if memo is None and _is_ours(x):
            memo = self.memos.setdefault(id(x.scope), {})
        return copy.deepcopy(x, memo)

    def __getattr__(self, name):
        return getattr(copy, name)


def _is_ours(x) -> bool:
    if not isinstance(x, ir.Block) or x.scope is None:
        return False
    return _under_roots(getattr(x.loc, "filename", None) or "", _state["roots"])


@functools.lru_cache(maxsize=4096)
def _under_roots(filename: str, roots: tuple) -> bool:
    return os.path.abspath(filename).startswith(roots)


_shim = _SharedMemoCopy()
_original = {}


def _inline_ir(self, *args, **kwargs):
    # the memos live for one inline_ir call: its two copies (the callee's IR, then an unmutated copy
    # of that) are of different scope objects, so they never share a memo
    _shim.memos.clear()
    try:
        return _original["inline_ir"](self, *args, **kwargs)
    finally:
        _shim.memos.clear()


def install() -> dict:
    """Install the fix (idempotent) unless ``PRISM_NUMBA_INLINE_COPY=numba`` is set or Numba's inliner
    has another shape; returns :func:`status`."""
    if _state["installed"]:
        return status()
    if os.environ.get(DISABLE_ENV, "").strip().lower() == "numba":
        _state["reason"] = f"{DISABLE_ENV}=numba set in the environment: Numba's own IR copying"
        return status()
    try:
        from numba.core import inline_closurecall as icc
        worker = icc.InlineWorker
        if getattr(icc, "copy", None) is not copy or not callable(getattr(worker, "inline_ir", None)):
            raise AttributeError("inline_closurecall.copy / InlineWorker.inline_ir")
    except (ImportError, AttributeError) as exc:
        _state["reason"] = f"not installed: Numba's inliner has another shape ({exc})"
        return status()
    _original.update(module=icc, inline_ir=worker.inline_ir)
    icc.copy = _shim
    worker.inline_ir = _inline_ir
    _state.update(installed=True, reason="installed: inlined PRISM functions copy their scope once per copy "
                                         "(numba/numba#8989)")
    return status()


def uninstall() -> dict:
    """Put Numba's own inliner back (for tests and comparisons); returns :func:`status`."""
    if _state["installed"]:
        icc = _original["module"]
        icc.copy = copy
        icc.InlineWorker.inline_ir = _original["inline_ir"]
        _state.update(installed=False, reason="uninstalled: Numba's own IR copying")
    return status()


def status() -> dict:
    """``{"installed": bool, "reason": str}``."""
    return {"installed": _state["installed"], "reason": _state["reason"]}
