"""prism.numba_inlining: Numba's inliner copies an inlined PRISM function's scope once per copy
instead of once per block, and the compiled code is the same with and without the fix."""
import copy
import io
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from numba import njit
from numba.core import ir
from numba.core.compiler import run_frontend

import prism  # noqa: F401  (installs the fix)
from prism import numba_inlining
from prism.contact import narrowphase


def _dump(block) -> str:
    out = io.StringIO()
    block.dump(out)
    return out.getvalue()


def _copies(func_ir, deepcopy):
    """Numba's copy_ir: each block of ``func_ir`` deep-copied on its own (through ``deepcopy``)."""
    numba_inlining._shim.memos.clear()          # what the inline_ir wrapper does around each inlining
    try:
        return {label: deepcopy(block) for label, block in func_ir.blocks.items()}
    finally:
        numba_inlining._shim.memos.clear()


def _count_var_copies(monkeypatch, func_ir, deepcopy) -> int:
    n = [0]
    original = ir.Var.__deepcopy__

    def counting(self, memo):
        n[0] += 1
        return original(self, memo)
    monkeypatch.setattr(ir.Var, "__deepcopy__", counting)
    _copies(func_ir, deepcopy)
    monkeypatch.setattr(ir.Var, "__deepcopy__", original)
    return n[0]


def test_the_fix_is_installed_on_import():
    assert numba_inlining.status()["installed"], numba_inlining.status()


def test_blocks_of_a_prism_function_copy_one_scope_and_the_same_statements(monkeypatch):
    func_ir = run_frontend(narrowphase._ee_closest.py_func)
    assert len(func_ir.blocks) > 10
    ours = _copies(func_ir, numba_inlining._shim.deepcopy)
    numbas = _copies(func_ir, copy.deepcopy)
    # the same statements, block by block
    for label, block in func_ir.blocks.items():
        assert _dump(ours[label]) == _dump(numbas[label]) == _dump(block)
        assert ours[label] is not block and ours[label].body[0] is not block.body[0]
    # one new scope for all the copied blocks, as the original's blocks share one, with the same variables
    scopes = {id(b.scope) for b in ours.values()}
    assert len(scopes) == 1 and id(func_ir.blocks[min(func_ir.blocks)].scope) not in scopes
    scope = next(iter(ours.values())).scope
    original = func_ir.blocks[min(func_ir.blocks)].scope
    assert sorted(scope.localvars._con) == sorted(original.localvars._con)
    # a variable redefined in the copy's scope is not in the original's
    scope.redefine("only_in_the_copy", loc=original.loc)
    assert "only_in_the_copy" not in original.localvars._con
    # each variable copied once, not once per block
    n_vars = len(original.localvars._con)
    assert _count_var_copies(monkeypatch, func_ir, numba_inlining._shim.deepcopy) <= n_vars


def _outside(a):
    s = 0.0
    for i in range(a.shape[0]):
        if a[i] > 0.0:
            s += a[i]
    return s


def test_functions_outside_prism_are_copied_by_numba_itself():
    func_ir = run_frontend(_outside)
    ours = _copies(func_ir, numba_inlining._shim.deepcopy)
    assert len(func_ir.blocks) > 2
    assert len({id(b.scope) for b in ours.values()}) == len(func_ir.blocks)     # one scope copy per block


def _ee_pair(pos, edge_nodes, edge_radius, edge_faces, edge_inward, fa, fb):
    return narrowphase._ee_closest(pos, edge_nodes, edge_radius, edge_faces, edge_inward, fa, fb)


def _compiled(installed: bool, args, monkeypatch):
    """_ee_pair compiled afresh (no cache) with or without the fix, inlining narrowphase._ee_closest
    and its helpers; returns (dispatcher, its result for ``args``, block copies the fix made)."""
    was = numba_inlining.status()["installed"]
    shared = [0]
    plain = numba_inlining._shim.deepcopy

    def counting(x, memo=None):
        shared[0] += memo is None and numba_inlining._is_ours(x)
        return plain(x, memo)
    monkeypatch.setattr(numba_inlining._shim, "deepcopy", counting)
    numba_inlining.uninstall() if not installed else numba_inlining.install()
    try:
        kernel = njit(error_model="numpy")(_ee_pair)
        result = kernel(*args)                     # compiles here
    finally:
        numba_inlining.install() if was else numba_inlining.uninstall()
        monkeypatch.setattr(numba_inlining._shim, "deepcopy", plain)
    return kernel, result, shared[0]


def _two_crossing_edges(rng):
    # two square pfacet pairs' rim edges crossing near (0, 0, 0): edge 0 along x, edge 1 along y
    pos = np.array([[-1, 0, 0.0], [1, 0, 0], [0, -1, 0.015], [0, 1, 0.015]], dtype=np.float64)
    pos += 0.01 * rng.standard_normal(pos.shape)
    edge_nodes = np.array([[0, 1], [2, 3]], dtype=np.int64)
    edge_radius = np.array([0.01, 0.01])
    edge_faces = -np.ones((2, 2), dtype=np.int64)
    edge_inward = np.zeros((2, 2, 3))
    return pos, edge_nodes, edge_radius, edge_faces, edge_inward


def test_an_inlining_kernel_compiles_to_the_same_machine_code_with_and_without_the_fix(monkeypatch):
    args = _two_crossing_edges(np.random.default_rng(3)) + (0, 1)
    with_fix, r1, n1 = _compiled(True, args, monkeypatch)
    without, r2, n2 = _compiled(False, args, monkeypatch)
    assert n1 > 10 and n2 == 0                     # the fix copied the inlined blocks in one, and only
    assert r1 == r2 and r1[0]                      # the edges cross within reach
    (sig,) = with_fix.signatures
    symbols = re.compile(r"_ZN[\w$.]+")            # mangled names carry per-compilation tags
    asm1 = symbols.sub("SYM", with_fix.inspect_asm(sig))
    asm2 = symbols.sub("SYM", without.inspect_asm(sig))
    lines1 = [ln for ln in asm1.splitlines() if ".size" not in ln]   # a symbol's string length
    lines2 = [ln for ln in asm2.splitlines() if ".size" not in ln]
    assert len(lines1) > 200 and lines1 == lines2


@pytest.mark.parametrize("value, installed", [(None, True), ("numba", False)])
def test_the_environment_can_leave_numbas_inliner_alone(value, installed):
    env = {k: v for k, v in os.environ.items() if k != numba_inlining.DISABLE_ENV}
    if value is not None:
        env[numba_inlining.DISABLE_ENV] = value
    out = subprocess.run([sys.executable, "-c", "import prism.numba_inlining as m; print(m.status()['installed'])"],
                         env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert out == str(installed)
