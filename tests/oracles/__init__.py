"""Independent reference solutions (minimal coordinates integrated by scipy at tight tolerance,
closed forms) that the tests compare twinbody against.

The long ones take tens of seconds in Python (the squeezer's 0.5 s paper scenario: ~20 s), and
several tests ask for the same one, as do CI's two passes (the portable build and the FMA build:
the oracles are plain numpy/scipy, so both builds' tests compare against the same numbers).
:func:`cached` keeps each solution in memory and in a file, keyed by the oracle module's source
text and the call's arguments: a change to an oracle recomputes it; a call with a Python callable
argument is not cached. The directory is ``$TWINBODY_ORACLE_CACHE`` (default
``tests/.oracle-cache``, ignored by git); delete it to recompute everything.
"""
from __future__ import annotations

import copy
import functools
import hashlib
import inspect
import os
import pickle
import sys
from pathlib import Path

import numpy as np

CACHE_DIR = Path(os.environ.get("TWINBODY_ORACLE_CACHE", Path(__file__).resolve().parent.parent / ".oracle-cache"))
_memory: dict[str, object] = {}


def _token(x):
    """A canonical, hashable form of an argument, or None when it cannot be keyed (callables)."""
    if callable(x):
        return None
    if isinstance(x, (list, tuple, np.ndarray)) or np.isscalar(x) and not isinstance(x, str):
        a = np.asarray(x)
        if a.dtype == object:
            return None
        return ("array", str(a.dtype), a.shape, a.tobytes())
    if x is None or isinstance(x, str):
        return x
    return None


def cached(fn):
    """Memoize an oracle's solver in memory and on disk (module docstring)."""
    source = hashlib.sha256(inspect.getsource(sys.modules[fn.__module__]).encode()).hexdigest()
    sig = inspect.signature(fn)

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        bound = sig.bind(*args, **kwargs)
        bound.apply_defaults()
        tokens = [(k, _token(v)) for k, v in bound.arguments.items()]
        if any(t is None and v is not None for (k, t), v in zip(tokens, bound.arguments.values())):
            return fn(*args, **kwargs)
        key = hashlib.sha256(pickle.dumps((fn.__module__.rsplit(".", 1)[-1], fn.__qualname__, source, tokens))).hexdigest()
        if key in _memory:
            return copy.deepcopy(_memory[key])  # a test may change what it was given
        path = CACHE_DIR / f"{key}.pickle"
        try:
            with open(path, "rb") as f:
                value = pickle.load(f)
        except Exception:  # absent, unreadable, or pickled under another import path: recompute
            value = fn(*args, **kwargs)
            try:
                CACHE_DIR.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                with open(tmp, "wb") as f:
                    pickle.dump(value, f)
                os.replace(tmp, path)  # whole or absent, whatever runs in parallel
            except OSError:
                pass
        _memory[key] = value
        return copy.deepcopy(value)

    return wrapper
