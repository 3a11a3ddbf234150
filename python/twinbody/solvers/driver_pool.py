"""The native IDA drivers a compiled scene keeps for its next runs (ida.solve)."""
from __future__ import annotations

import weakref

from ..model import CompiledScene


class DriverPool:
    """The native IDA drivers kept on a compiled scene for its next runs (cs.memo["ida-drivers"]):
    a run that ends well leaves its DaeSystem and driver there, under a key of every option that
    shaped them, and the next run of those options takes them (DaeSystem::begin_run,
    IdaNative::begin_run: the state of new ones; the same results bit for bit,
    tests/test_driver_pool.py) instead of making a system, a driver and IDA's memory again (as a
    Drake simulator is built once and advanced from many states). A failed or interrupted run
    frees its driver; a run taking a kept driver owns it alone until it ends (threads running one
    compiled scene each make their own). At most SIZE option sets per compiled scene (the oldest
    freed), none above MAX_N unknowns, MAX_N_DENSE with a dense Jacobian (their memory); release()
    frees every kept driver."""

    SIZE = 4
    MAX_N = 2000       # DAE unknowns above which a driver is not kept (its vectors and sparse matrix)
    MAX_N_DENSE = 400  # likewise with a dense Jacobian (8 n^2 bytes: 1.3 MB at 400)
    _kept = weakref.WeakSet()  # every kept entry (release)

    class Entry:  # (the run's integrator_maker is made again: a kept closure over cs would be a cycle)
        __slots__ = ("sys", "solver", "__weakref__")

    @staticmethod
    def key(*options):
        """The pool's key of a run's options (ida.solve passes every option and module setting its
        system and driver are made from; ida_backends' own are added here), or None (an option that
        does not hash: that run makes its own)."""
        from . import ida_backends as ib

        key = (*options, tuple(sorted(ib.TUNING.items())), ib.PROFILE, ib.ONE_PASS_OUTPUTS)
        try:
            hash(key)
        except TypeError:
            return None
        return key

    @classmethod
    def take(cls, cs: CompiledScene, key):
        """The entry kept for key (now this run's alone), or None."""
        pool = cs.memo.get("ida-drivers")
        entry = pool.pop(key, None) if pool and key is not None else None
        if entry is None or not entry.solver.alive:
            return None
        cls._kept.discard(entry)
        return entry

    @classmethod
    def keep(cls, cs: CompiledScene, key, sys, solver, linear_solver_used: str) -> bool:
        """Keep a run's system and driver for the next run of key; False: not kept (the caller frees it)."""
        from .ida_backends import STRUCTURE

        if sys.n > (cls.MAX_N_DENSE if STRUCTURE[linear_solver_used] == "dense" else cls.MAX_N):
            return False
        entry = cls.Entry()
        entry.sys, entry.solver = sys, solver
        pool = cs.memo.setdefault("ida-drivers", {})
        old = pool.pop(key, None)  # (another run of key kept its own meanwhile)
        pool[key] = entry
        cls._kept.add(entry)
        if old is not None:
            old.solver.close()
        for k in list(pool)[:-cls.SIZE]:  # the oldest beyond SIZE (a copy of the keys: other threads may add)
            gone = pool.pop(k, None)
            if gone is not None:
                gone.solver.close()
        return True

    @classmethod
    def release(cls) -> int:
        """Free every kept driver (their SUNDIALS objects); returns how many."""
        entries = list(cls._kept)
        for e in entries:
            e.solver.close()
        cls._kept.clear()
        return len(entries)

    @classmethod
    def count(cls) -> int:
        """Drivers kept (alive) over every compiled scene."""
        return sum(1 for e in list(cls._kept) if e.solver.alive)
