"""The memory of a run's output rows (RunRecorder's buffers): large ones in one block of huge pages,
blocks kept for the next run.

A 4,001-output run of the squeezer writes 3.4 MB of rows. On 4 kB pages each page's first touch is
a page fault; measured on a virtual machine here, 0.64-0.69 ns a byte (0.56 us a 850-byte MBD row:
more than the row's own interpolation and checks), against 0.11-0.19 ns a byte on 2 MB pages
(benchmarks/overhead.md, "Session 12"). So the buffers of a run above BLOCK_MIN bytes are views of
one anonymous mapping asked to be backed by transparent huge pages (MADV_HUGEPAGE: where the kernel
has them off, the same 4 kB pages as before). When the last view of a block is gone (the Result
and every array taken from it dropped), the block is kept for the next run (POOL_BYTES at most),
so repeated runs (sweeps, benchmarks) write into pages already there, as glibc's heap gives
smaller buffers. ``release()`` unmaps the kept blocks.
"""
from __future__ import annotations

import math
import mmap
import threading
import weakref

import numpy as np

HUGE = 2 << 20          # bytes of a huge page (x86-64, aarch64 with 4 kB base pages)
BLOCK_MIN = 512 << 10   # a run's row buffers of at least this many bytes come in one block
POOL_BYTES = 32 << 20   # the blocks kept for later runs, at most (the oldest unmapped first)
ALIGN = 64              # each buffer's start in its block (a cache line)

_lock = threading.Lock()
_kept: list[mmap.mmap] = []  # free blocks, oldest first


def _new_block(nbytes: int) -> mmap.mmap:
    mm = mmap.mmap(-1, nbytes + HUGE, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)  # + HUGE: room to align
    if hasattr(mmap, "MADV_HUGEPAGE"):
        try:
            mm.madvise(mmap.MADV_HUGEPAGE)
        except OSError:  # (a kernel without transparent huge pages: 4 kB pages as any other memory)
            pass
    return mm


def _take(nbytes: int) -> mmap.mmap:
    """A kept block of at least nbytes (and at most twice: a large block is not held by a small
    run), else a new one."""
    with _lock:
        fits = [i for i, mm in enumerate(_kept) if nbytes <= len(mm) - HUGE <= 2 * nbytes]
        if fits:
            return _kept.pop(min(fits, key=lambda i: len(_kept[i])))
    return _new_block(nbytes)


def _give(mm: mmap.mmap) -> None:
    """A block none of whose views is alive any more: kept, or unmapped beyond POOL_BYTES."""
    with _lock:  # (a block not kept is unmapped when its last reference goes: no close() here, where
        #          the dying array may still hold its buffer)
        if len(mm) - HUGE <= POOL_BYTES:
            _kept.append(mm)
        while sum(len(b) - HUGE for b in _kept) > POOL_BYTES:
            _kept.pop(0)


def release() -> None:
    """Unmap every kept block (their memory back to the system)."""
    with _lock:
        _kept.clear()


def kept_bytes() -> int:
    """The bytes of the blocks kept for later runs."""
    with _lock:
        return sum(len(b) - HUGE for b in _kept)


def buffers(capacity: int, shapes: dict[str, tuple]) -> dict[str, np.ndarray]:
    """Float64 buffers of ``capacity`` rows of each shape (uninitialized, as np.empty): views of one
    block of huge pages when they add up to BLOCK_MIN bytes or more, else np.empty each."""
    sizes = {k: 8 * capacity * math.prod(s) for k, s in shapes.items()}  # (math.prod: np.prod ~9 us a call)
    total = sum(-(-n // ALIGN) * ALIGN for n in sizes.values())
    if total < BLOCK_MIN:
        return {k: np.empty((capacity, *s)) for k, s in shapes.items()}
    span = -(-total // HUGE) * HUGE  # whole huge pages
    mm = _take(span)
    whole = np.frombuffer(mm, np.uint8)  # (its base is the block; every view below has it as base)
    weakref.finalize(whole, _give, mm)
    at = (-whole.ctypes.data) % HUGE  # the first huge page boundary in the block
    out = {}
    for k, s in shapes.items():
        out[k] = whole[at:at + sizes[k]].view(np.float64).reshape((capacity, *s))
        at += -(-sizes[k] // ALIGN) * ALIGN
    return out
