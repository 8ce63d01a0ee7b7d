"""A software prefetch for Numba kernels: ``prefetch(a, i, write)`` asks the CPU to bring the cache
line of ``a[i, 0, ...]`` in (LLVM's ``llvm.prefetch``: a hint, no effect on results)."""
from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic

__all__ = ["prefetch"]


@intrinsic
def prefetch(typingctx, arr, i, write):
    """Prefetch the line of row ``i`` of array ``arr`` into all cache levels; ``write`` (a literal
    bool) marks a line about to be written (``prefetchw`` on x86)."""
    if not isinstance(arr, types.Array) or not isinstance(i, types.Integer) \
            or not isinstance(write, types.BooleanLiteral):
        return None
    rw = 1 if write.literal_value else 0
    sig = types.void(arr, i, write)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = [args[1]] + [context.get_constant(types.intp, 0)] * (aryty.ndim - 1)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, idx, wraparound=False)
        i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        builder.call(fn, [i8p, ir.Constant(i32, rw), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen
