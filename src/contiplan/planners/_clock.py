"""A monotonic clock readable from compiled (numba) code, in functions that stay cached.

numba has no clock of its own and cannot cache a function that calls a ctypes object; this
intrinsic calls the C library's ``clock_gettime`` directly (about 20 ns), resolved by symbol
name when the compiled code is loaded (Linux and macOS; on other systems a kernel that uses it
fails to compile).
"""

from __future__ import annotations

import sys

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

# CLOCK_MONOTONIC: 1 on Linux, 6 on macOS.
_MONOTONIC = 6 if sys.platform == "darwin" else 1


@intrinsic
def _clock_gettime(typingctx):
    def codegen(context, builder, signature, args):
        i32, i64 = ir.IntType(32), ir.IntType(64)
        timespec = ir.LiteralStructType([i64, i64])
        function = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]), "clock_gettime"
        )
        spec = cgutils.alloca_once(builder, timespec)
        builder.call(function, [ir.Constant(i32, _MONOTONIC), spec])
        zero = ir.Constant(i32, 0)
        seconds = builder.load(builder.gep(spec, [zero, zero]))
        nanoseconds = builder.load(builder.gep(spec, [zero, ir.Constant(i32, 1)]))
        double = ir.DoubleType()
        return builder.fadd(
            builder.sitofp(seconds, double),
            builder.fmul(builder.sitofp(nanoseconds, double), ir.Constant(double, 1e-9)),
        )

    return types.float64(), codegen


@njit(cache=True)
def monotonic_s():
    """Seconds of the monotonic clock (an arbitrary origin), from compiled code."""
    return _clock_gettime()
