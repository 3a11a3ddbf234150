"""A Result's columns: the names a solver stores (STORED) and those derived from them (DERIVED)
through the core model's outputs (Deriver), in blocks of BLOCK rows; a column of a results file
(Column) that loads, and derives, only the rows it is indexed by."""
from __future__ import annotations

from typing import Callable

import numpy as np


# the columns a solver records; names as in the HDF5 file
STORED = ("t", "q", "v", "a", "multipliers", "energy/work", "energy/dissipated", "energy/penalty",
          "inputs")  # (inputs: the values held at each row, scenes with {input = v} drives only)


# derived columns: (output group of DaeSystem.outputs, its key, the component of that key or None)
DERIVED = {"reaction_force": ("reactions", "reaction_force", None),
           "reaction_torque": ("reactions", "reaction_torque", None),
           "actuator_force": ("actuators", "actuator_force", None),
           "actuator_torque": ("actuators", "actuator_torque", None),
           "joint_coordinates": ("coordinates", "coordinates", None),
           "joint_violation": ("violations", "violation", None),
           "joint_velocity_violation": ("violations", "velocity_violation", None),
           "spring_values": ("springs", "spring", None),
           "drive_values": ("drives", "drive", None),
           "drive_power": ("drives", "drive_power", None),
           "energy/kinetic": ("energy", "energy", 0),
           "energy/potential": ("energy", "energy", 1)}

ENERGY_KEYS = ("kinetic", "potential", "work", "dissipated", "penalty")

UNITS = {"t": "s", "q": "m, rad", "v": "m/s, rad/s", "a": "m/s^2, rad/s^2", "reaction_force": "N",
         "reaction_torque": "N m", "joint_violation": "m", "spring_values": "m, m/s, N, m", "drive_values": "N m",
         "energy": "J"}

BLOCK = 1 << 15  # rows a file-backed column loads and derives at a time


class Column(np.lib.mixins.NDArrayOperatorsMixin):
    """A column of a file-backed Result: ``col[i]``, ``col[a:b]``, ``col[a:b, k]`` load only those
    rows (``fetch(lo, hi)`` gives rows lo .. hi - 1); ``np.asarray(col)``, arithmetic and numpy
    functions load it whole."""

    dtype = np.dtype(float)

    def __init__(self, rows: int, row_shape: tuple, fetch: Callable[[int, int], np.ndarray], name: str = ""):
        self.shape = (int(rows), *row_shape)
        self._fetch = fetch
        self.name = name

    ndim = property(lambda self: len(self.shape))
    size = property(lambda self: int(np.prod(self.shape, dtype=np.int64)))

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"Column({self.name!r}, shape {self.shape}, read from the file when indexed)"

    def rows(self, lo: int, hi: int) -> np.ndarray:
        lo, hi = max(0, int(lo)), min(self.shape[0], int(hi))
        if hi <= lo:
            return np.empty((0, *self.shape[1:]))
        return np.asarray(self._fetch(lo, hi), float)

    def __getitem__(self, key):
        if not isinstance(key, tuple):
            key = (key,)
        rk, rest = key[0], key[1:]
        n = self.shape[0]
        if rk is Ellipsis or rk is None:
            return np.asarray(self)[key]
        if isinstance(rk, (int, np.integer)):
            i = int(rk) + (n if rk < 0 else 0)
            if not 0 <= i < n:
                raise IndexError(f"row {int(rk)} out of range for {n} rows")
            row = self.rows(i, i + 1)[0]
            return row[rest] if rest else row
        if isinstance(rk, slice):
            r = range(n)[rk]
            if len(r) == 0:
                out = np.empty((0, *self.shape[1:]))
            else:
                lo, hi = min(r[0], r[-1]), max(r[0], r[-1]) + 1
                block = self.rows(lo, hi)
                out = block if r.step == 1 else block[np.arange(len(r)) * r.step + (r[0] - lo)]
        else:
            idx = np.asarray(rk)
            if idx.dtype == bool:
                idx = np.flatnonzero(idx)
            idx = np.where(idx < 0, idx + n, idx).astype(np.int64)
            if len(idx) and (idx.min() < 0 or idx.max() >= n):
                raise IndexError(f"row index out of range for {n} rows")
            uniq, inv = np.unique(idx, return_inverse=True)
            parts = [self.rows(a, b) for a, b in _runs(uniq)]
            out = (np.concatenate(parts) if parts else np.empty((0, *self.shape[1:])))[inv]
        return out[(slice(None),) + rest] if rest else out

    def __array__(self, dtype=None, copy=None):
        a = self.rows(0, self.shape[0])
        return a if dtype is None else a.astype(dtype)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        inputs = tuple(np.asarray(x) if isinstance(x, Column) else x for x in inputs)
        if "out" in kwargs:
            kwargs["out"] = tuple(np.asarray(x) if isinstance(x, Column) else x for x in kwargs["out"])
        return getattr(ufunc, method)(*inputs, **kwargs)

    def __iter__(self):
        for lo in range(0, self.shape[0], BLOCK):
            yield from self.rows(lo, lo + BLOCK)

    def blocks(self, size: int = BLOCK):
        """(first row, rows) over the column in blocks."""
        for lo in range(0, self.shape[0], size):
            yield lo, self.rows(lo, lo + size)

    def copy(self) -> np.ndarray:
        return np.asarray(self).copy()

    def tolist(self) -> list:
        return np.asarray(self).tolist()

    def __getattr__(self, name):  # max, min, mean, sum, astype, ... of the loaded array
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(np.asarray(self), name)


def _runs(sorted_idx: np.ndarray):
    """Contiguous runs (lo, hi) of sorted unique row indices."""
    if not len(sorted_idx):
        return []
    cut = np.flatnonzero(np.diff(sorted_idx) != 1) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(sorted_idx)]])
    return [(int(sorted_idx[a]), int(sorted_idx[b - 1]) + 1) for a, b in zip(starts, ends)]


def _combine(fn, *cols):
    """fn of columns row by row: arrays in memory, a Column of a file-backed Result."""
    if not any(isinstance(c, Column) for c in cols):
        return fn(*cols)
    c0 = cols[0]
    return Column(len(c0), c0.shape[1:], lambda lo, hi: fn(*(np.asarray(c[lo:hi]) for c in cols)), "energy")


def unwrap_rows(p: np.ndarray, prev: np.ndarray | None = None, carry: np.ndarray | None = None):
    """np.unwrap(p, axis=0) (its arithmetic, bit for bit), continued from the row before (``prev``,
    raw) whose accumulated correction was ``carry``: unwrapping a column block by block equals
    unwrapping it whole. Returns (unwrapped, the accumulated correction at the last row)."""
    period = 2 * np.pi
    high = period / 2
    low = -high
    full = p if prev is None else np.concatenate([prev[None], p])
    dd = np.diff(full, axis=0)
    ddmod = np.mod(dd - low, period) + low
    np.copyto(ddmod, high, where=(ddmod == low) & (dd > 0))
    ph = ddmod - dd
    np.copyto(ph, 0, where=abs(dd) < high)
    up = np.array(p, copy=True, dtype=float)
    if prev is None:
        acc = ph.cumsum(axis=0)
        up[1:] = p[1:] + acc
    else:
        acc = np.concatenate([carry[None], ph]).cumsum(axis=0)[1:]
        up = p + acc
    last = acc[-1] if len(acc) else (np.zeros(p.shape[1:]) if carry is None else carry)
    return up, last


def _sub(col, key: tuple):
    """col[:, *key]: a numpy view, or a Column of those components (loaded when indexed)."""
    if not isinstance(col, Column):
        return col[(slice(None),) + key]
    probe = np.empty((1, *col.shape[1:]))[(slice(None),) + key]
    return Column(len(col), probe.shape[1:], lambda lo, hi: col.rows(lo, hi)[(slice(None),) + key], col.name)


class Deriver:
    """The derived groups of stored rows, through the core model: ``system`` (a DaeSystem of the
    run), else one made from the compiled scene's ``model`` (a _core.Model), else from ``recipe`` (the scene text and
    the compile options a Result's meta records: a file read in another process)."""

    def __init__(self, system=None, model=None, recipe: tuple[str, dict] | None = None):
        self._system, self._model, self._recipe = system, model, recipe

    def system(self):
        if self._system is None:
            from . import _core

            if self._model is None:
                import tomllib

                from .model import compile_scene
                from .scenes.scene import Scene

                text, opts = self._recipe
                self._model = compile_scene(Scene.from_dict(tomllib.loads(text)), **opts).model
            self._system = _core.DaeSystem(self._model)
        return self._system

    def __call__(self, groups: tuple[str, ...], t, q, v, lam, inputs=None) -> dict:
        """``inputs``: the inputs held at each row (None: the scene's values)."""
        from . import _core

        mask = 0
        for g in groups:
            mask |= _core.OUTPUT_GROUPS[g]
        return self.system().outputs(t, q, v, lam, mask, inputs)


def _planar_squeeze(a: np.ndarray) -> np.ndarray:
    return a[..., 0] if a.ndim == 3 and a.shape[2] == 1 else a


def _from_outputs(name: str, outs: dict) -> np.ndarray | None:
    """Column ``name`` from a dict of DaeSystem.outputs arrays (None: not there)."""
    _, key, comp = DERIVED[name]
    a = outs.get(key)
    if a is None:
        return None
    a = np.asarray(a, float)
    if comp is not None:
        return a[:, comp]
    return _planar_squeeze(a) if name in ("reaction_torque", "actuator_torque") else a
