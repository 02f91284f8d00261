"""Atomics and a spinning barrier for threads that stay inside one parallel region (numba).

A numba ``prange`` region costs ~2.5 us to enter and leave on this VM (more with many arguments), which a
step of ~50 us paid once per step. kernel.run_block instead keeps one region for a whole block of steps and
meets at a barrier twice a step (~0.2 us for both). numba has no atomics, so these are LLVM's, through
``intrinsic``: sequentially consistent read-modify-writes and acquire loads on int64 array elements, which
also order the plain loads and stores around them, so what a thread wrote before a barrier is what the
others read after it.

A spinning barrier deadlocks if the region's iterations do not all run at once (a pool with fewer threads
than iterations runs some after others). ``join`` therefore lets the threads in only if all of them have
arrived within a timeout, and otherwise closes the region so that every late one leaves at once: the
caller then steps the block the ordinary way.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

# slots of a sync array (int64, >= SYNC_LEN): each on a cache line of its own
ARRIVED, GENERATION, JOINED = 0, 8, 16
SYNC_LEN = 64
CLOSED = -(1 << 40)  # JOINED once join timed out: a late thread adds 1 and still reads a negative count


def _pointer(context, builder, ary_type, ary, idx):
    a = context.make_array(ary_type)(context, builder, ary)
    return cgutils.get_item_pointer(context, builder, ary_type, a, [idx])


@intrinsic
def atomic_add(typingctx, ary, idx, val):
    """ary[idx] += val atomically; returns the value before."""

    def codegen(context, builder, sig, args):
        return builder.atomic_rmw("add", _pointer(context, builder, sig.args[0], args[0], args[1]), args[2],
                                  "seq_cst")  # fmt: skip

    return types.int64(ary, idx, val), codegen


@intrinsic
def atomic_load(typingctx, ary, idx):
    """ary[idx], read with acquire ordering (never hoisted out of a spinning loop)."""

    def codegen(context, builder, sig, args):
        return builder.load_atomic(_pointer(context, builder, sig.args[0], args[0], args[1]), "acquire", 8)

    return types.int64(ary, idx), codegen


@intrinsic
def atomic_cas(typingctx, ary, idx, expected, new):
    """ary[idx] = new if it is ``expected``, atomically; returns the value before."""

    def codegen(context, builder, sig, args):
        ptr = _pointer(context, builder, sig.args[0], args[0], args[1])
        pair = builder.cmpxchg(ptr, args[2], args[3], "seq_cst", "seq_cst")
        return builder.extract_value(pair, 0)

    return types.int64(ary, idx, expected, new), codegen


@intrinsic
def cycles(typingctx):
    """The CPU's cycle counter: a cheap clock for a timeout."""

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")  # fmt: skip
        return builder.call(fn, [])

    return types.int64(), codegen


@njit(cache=True, inline="always")
def barrier(sync, n, gen):
    """Wait until all ``n`` threads have called it for the ``gen``-th time; returns gen + 1 (each thread
    keeps its own count). The last to arrive resets the count and opens the next generation."""
    if atomic_add(sync, ARRIVED, 1) == n - 1:
        atomic_add(sync, ARRIVED, -n)
        atomic_add(sync, GENERATION, 1)
    else:
        while atomic_load(sync, GENERATION) == gen:
            pass
    return gen + 1


@njit(cache=True, inline="always")
def join(sync, n, timeout):
    """Enter the region with the other threads: True once all ``n`` have arrived, False for every one of
    them if they did not within ``timeout`` cycles of a waiting one (which then closes the region)."""
    if atomic_add(sync, JOINED, 1) < 0:
        return False
    start = cycles()
    while True:
        k = atomic_load(sync, JOINED)
        if k == n:
            return True
        if k < 0:
            return False
        if cycles() - start > timeout and atomic_cas(sync, JOINED, k, CLOSED) == k:
            return False
