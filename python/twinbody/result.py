"""The Result both solution paths return, and its HDF5 and CSV files.

Everything is an array over the output times ``t`` (n,). Reaction forces are the force the joint's
first body (or the ground) exerts on its second body at the joint point, world frame; spring
tension is positive when the spring pulls its ends together. Units are SI and every CSV column
names its unit.

A solver records per output the state (``STORED``: t, q, v, a, the multipliers, the energy
integrals; the FE path also its penalty deflections as ``joint_violation``); everything else
(reactions, joint coordinates, violations, springs, drives, kinetic and potential energy) is
derived from it through the core model (``DaeSystem.outputs``) when first read, one group of
``DERIVED`` at a time, and kept: a run pays only for the outputs it reads. A Result holds its
columns in memory, or reads them from its HDF5 file (``Result.open``, ``simulate(...,
keep="file")``): then every column is a :class:`Column` whose slices load (and derive) only their
rows, and ``np.asarray(column)`` loads it whole. A pickled Result carries every array (derived
ones computed first): it needs neither the file nor the scene where it is unpickled.
"""
from __future__ import annotations

import csv
import json
import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _core
from .errors import TwinbodyError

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


@dataclass
class BodyView:
    position: np.ndarray          # (n, dim) m, centre of mass, world
    angle: np.ndarray | None      # planar: (n,) rad; spatial and particles: None (see orientation)
    velocity: np.ndarray          # (n, dim) m/s, world
    angular_velocity: np.ndarray | None  # planar: (n,) rad/s; spatial: (n, 3) rad/s in the body frame; particles: None
    acceleration: np.ndarray      # (n, dim) m/s^2
    angular_acceleration: np.ndarray | None  # planar (n,); spatial (n, 3) body frame, rad/s^2; particles: None
    orientation: np.ndarray | None = None  # spatial: (n, 4) unit quaternion [e0, e1, e2, e3], body to world
    kind: str = "rigid"           # "rigid" or "particle" (a point mass: position and velocity only)


class JointView:
    """One joint's columns, each derived when first read (a Result pays only for what it reads)."""

    def __init__(self, res: "Result", j: int):
        self._res, self._j = res, j
        r0, n = res.joint_rows[j]
        self._rows = slice(r0, r0 + n)
        types = res.names.get("joint_types") or ["revolute"] * len(res.names["joints"])
        self._idx = list(JOINT_COORDINATES.get(types[j], ()))

    def _get(self, name: str, *key):
        return _sub(self._res._col(name), (self._j,) + key)

    def _coordinates(self):
        """(n, 4) translation, rotation and their rates; an imported model's joint in the file's
        coordinates (its offsets, and the rotation on the branch the model starts on)."""
        c = self._get("joint_coordinates")
        model = self._res.meta.get("joint_coordinates", {}).get(self._res.names["joints"][self._j])
        if model is None or not len(c):
            return c
        off, start = model["offset"], model["start"]
        turns = 2 * math.pi * round((start[1] - (float(c[0, 1]) + off[1])) / (2 * math.pi))  # the branch it starts on

        def move(x):
            x = np.array(x, float)
            x[:, 0] += off[0]
            x[:, 1] += off[1]
            x[:, 1] += turns
            return x
        return _combine(move, c)

    @property
    def force(self) -> np.ndarray:
        """(n, dim) N: constraint reaction of body1 (or ground) on body2 at the joint point, world."""
        return self._get("reaction_force")

    @property
    def torque(self) -> np.ndarray:
        """planar (n,), spatial (n, 3) N m: its moment about the joint point, world."""
        return self._get("reaction_torque")

    @property
    def violation(self) -> np.ndarray:
        """(n,) max |C| of the joint's rows (m)."""
        return self._get("joint_violation")

    @property
    def velocity_violation(self) -> np.ndarray:
        """(n,) max |dC/dt| (m/s)."""
        return self._get("joint_velocity_violation")

    @property
    def multipliers(self) -> np.ndarray:
        """(n, rows) raw multipliers (MBD) or penalty forces (FE)."""
        return _sub(self._res.multipliers, (self._rows,))

    @property
    def coordinates(self) -> np.ndarray:
        """(n, k) relative coordinates along/about the axis (m, rad; rotation unwrapped)."""
        return _sub(self._coordinates(), (self._idx,))

    @property
    def coordinate_rates(self) -> np.ndarray:
        """(n, k) their rates."""
        return _sub(self._coordinates(), ([2 + i for i in self._idx],))

    @property
    def actuator_force(self) -> np.ndarray:
        """Like force: the actuators acting across the joint, body1 on body2."""
        return self._get("actuator_force")

    @property
    def actuator_torque(self) -> np.ndarray:
        """Like torque."""
        return self._get("actuator_torque")

    @property
    def total_force(self) -> np.ndarray:
        """Constraint reaction plus actuator force: the whole load body1 puts on body2 through the joint."""
        return self.force + self.actuator_force

    @property
    def total_torque(self) -> np.ndarray:
        return self.torque + self.actuator_torque


def _coordinate_tables():
    """The joint coordinates each joint type has, as the core's joint list declares them
    (_core.joint_info): slots into the coordinate block (slot 0, slot 1, their rates), in the type's
    order, and their CSV labels ("<name> [m]" for translations, "<name> [rad]" for rotations). A
    keyword names the same coordinates in both dimensions (the Result names types by keyword)."""
    slots: dict[str, tuple[int, ...]] = {}
    labels: dict[str, tuple[str, ...]] = {}
    for key, info in _core.joint_info.items():
        if info["motion"]:
            continue
        kw = key.rsplit("/", 1)[0]
        s = tuple(slot for _, slot in info["coordinates"])
        lab = tuple(f"{n} [{'m' if n.startswith('translation') else 'rad'}]" for n, _ in info["coordinates"])
        if slots.setdefault(kw, s) != s or labels.setdefault(kw, lab) != lab:
            raise AssertionError(f"joint type {kw!r} names other coordinates in 2-D and 3-D (joint_list.hpp)")
    return slots, labels


# which joint coordinates each joint type has: slots into (translation, rotation) of the coordinate block
JOINT_COORDINATES, COORDINATE_LABELS = _coordinate_tables()


@dataclass
class SpringView:
    length: np.ndarray   # (n,) m
    rate: np.ndarray     # (n,) m/s
    force: np.ndarray    # (n,) N, tension positive
    free_length: np.ndarray  # (n,) m


class Energy:
    """The energies of a Result (J, over the output times), read when asked for."""

    def __init__(self, res: "Result"):
        self._res = res

    kinetic = property(lambda self: self._res._col("energy/kinetic"))
    potential = property(lambda self: self._res._col("energy/potential"))
    work = property(lambda self: self._res._col("energy/work"), doc="work done by the drives since t0")
    dissipated = property(lambda self: self._res._col("energy/dissipated"),
                          doc="energy dissipated by dampers (and penalty dampers) since t0")
    penalty = property(lambda self: self._res._col("energy/penalty"),
                       doc="energy stored in penalty springs (FE path; zero on the MBD path)")

    @property
    def total(self) -> np.ndarray:
        """Kinetic + potential (springs, gravity) + penalty energy (J)."""
        return _combine(lambda k, v, p: k + v + p, self.kinetic, self.potential, self.penalty)

    @property
    def balance(self) -> np.ndarray:
        """total - work + dissipated: constant in an exact solution (J)."""
        return _combine(lambda k, v, p, w, d: k + v + p - w + d, self.kinetic, self.potential, self.penalty,
                        self.work, self.dissipated)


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
    run), else one made from the compiled ``model`` dict, else from ``recipe`` (the scene text and
    the compile options a Result's meta records: a file read in another process)."""

    def __init__(self, system=None, model: dict | None = None, recipe: tuple[str, dict] | None = None):
        self._system, self._model, self._recipe = system, model, recipe

    def system(self):
        if self._system is None:
            from . import _core

            if self._model is None:
                import tomllib

                from .model import compile_scene
                from .scene import Scene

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


class Result:
    """Outputs of one run (either path). See the module docstring for conventions."""

    _ARRAYS = ("t", "q", "v", "a", "multipliers", "reaction_force", "reaction_torque", "joint_violation",
               "joint_velocity_violation", "spring_values", "drive_values", "actuator_force", "actuator_torque",
               "joint_coordinates")

    def __init__(self, *, t, q, v, a, multipliers, work, dissipated, names: dict, joint_rows, stats: dict, meta: dict,
                 outputs: dict | None = None, penalty_energy=None, body_layout=None, body_kinds=None,
                 derive: Deriver | None = None, dim: int | None = None, store=None, inputs=None):
        """Arrays in memory (``store`` None): the stored columns, ``outputs`` any derived ones
        (DaeSystem.outputs keys; joint coordinates raw, unwrapped here), the rest through
        ``derive``. ``store`` (twinbody.stream.FileStore): the columns are the file's."""
        self._store = store
        self._deriver = derive
        self._lazy: dict[str, Column] = {}
        self._blocks: OrderedDict = OrderedDict()  # file-backed: recently derived blocks
        self._carries = None  # file-backed: unwrap state at each block start
        cols = {"t": t, "q": q, "v": v, "a": a, "multipliers": multipliers, "energy/work": work,
                "energy/dissipated": dissipated}
        if store is None:
            cols = {k: np.asarray(x, float) for k, x in cols.items()}
            n = len(cols["t"])
            cols["energy/penalty"] = np.zeros(n) if penalty_energy is None else np.asarray(penalty_energy, float)
            if inputs is not None:
                cols["inputs"] = np.asarray(inputs, float)
            for name in DERIVED:
                x = _from_outputs(name, outputs or {})
                if x is not None:
                    cols[name] = x
            if "joint_coordinates" in cols and len(cols["joint_coordinates"]):
                c = cols["joint_coordinates"].copy()
                c[:, :, 1] = unwrap_rows(c[:, :, 1])[0]
                cols["joint_coordinates"] = c
        else:
            cols = dict(store.columns)
        self._src = cols
        self.names = {k: list(v) for k, v in names.items()}
        nb = len(self.names.get("bodies", []))
        if dim is None:
            rf = cols.get("reaction_force")
            dim = rf.shape[2] if rf is not None and rf.ndim == 3 else 2
        self.dim = int(dim)
        if body_layout is None:  # every body rigid: the fixed layout of the dimension
            nq, nv = (7, 6) if self.dim == 3 else (3, 3)
            body_layout = [(nq * b, nq, nv * b, nv) for b in range(nb)]
        # (iq, nq, iv, nv) per body: its coordinates in q, its velocities in v
        self.body_layout = [tuple(int(x) for x in r) for r in body_layout]
        self.body_kinds = list(body_kinds) if body_kinds is not None else ["rigid"] * nb
        self.joint_rows = [tuple(r) for r in joint_rows]
        self.stats = dict(stats)
        self.meta = dict(meta)
        self.energy = Energy(self)

    # ---- columns ---------------------------------------------------------------------------------
    t = property(lambda self: self._col("t"))
    q = property(lambda self: self._col("q"))
    v = property(lambda self: self._col("v"))
    a = property(lambda self: self._col("a"))
    multipliers = property(lambda self: self._col("multipliers"))
    reaction_force = property(lambda self: self._col("reaction_force"))
    reaction_torque = property(lambda self: self._col("reaction_torque"))
    actuator_force = property(lambda self: self._col("actuator_force"))
    actuator_torque = property(lambda self: self._col("actuator_torque"))
    joint_coordinates = property(lambda self: self._col("joint_coordinates"))
    joint_violation = property(lambda self: self._col("joint_violation"))
    joint_velocity_violation = property(lambda self: self._col("joint_velocity_violation"))
    spring_values = property(lambda self: self._col("spring_values"))
    drive_values = property(lambda self: self._col("drive_values"))
    drive_power = property(lambda self: self._col("drive_power"))

    @property
    def file_backed(self) -> bool:
        """Whether the columns are read from the Result's file (Result.open, keep="file")."""
        return self._store is not None

    def _col(self, name: str):
        got = self._src.get(name)
        if got is not None:
            return got
        if name not in DERIVED:
            raise KeyError(name)
        if self._deriver is None:
            raise TwinbodyError(f"this result has no {name.replace('_', ' ')} and no model to derive it from")
        if self._store is None:
            self._derive_all(DERIVED[name][0])
            return self._src[name]
        if name not in self._lazy:
            self._lazy[name] = Column(len(self), self._row_shape(name), lambda lo, hi: self._derived_rows(name, lo, hi),
                                      name)
        return self._lazy[name]

    def __len__(self) -> int:
        return len(self._src["t"])

    def _row_shape(self, name: str) -> tuple:
        nj, ns, nd = (len(self.names.get(k, [])) for k in ("joints", "springs", "drives"))
        nt = 3 if self.dim == 3 else None
        return {"reaction_force": (nj, self.dim), "actuator_force": (nj, self.dim),
                "reaction_torque": (nj, nt) if nt else (nj,), "actuator_torque": (nj, nt) if nt else (nj,),
                "joint_coordinates": (nj, 4), "joint_violation": (nj,), "joint_velocity_violation": (nj,),
                "spring_values": (ns, 4), "drive_values": (nd,), "drive_power": (nd,), "energy/kinetic": (),
                "energy/potential": ()}[name]

    def _derive_all(self, *groups: str) -> None:
        """Memory: compute derived groups over every row (one pass through the model) and keep them."""
        s = self._src
        outs = self._deriver(groups, s["t"], s["q"], s["v"], s["multipliers"], s.get("inputs"))
        for name, (g, _, _) in DERIVED.items():
            if g in groups and name not in s:
                x = _from_outputs(name, outs)
                if name == "joint_coordinates" and len(x):
                    x[:, :, 1] = unwrap_rows(x[:, :, 1])[0]
                s[name] = x

    def _derive_block(self, group: str, b: int) -> dict:
        """File-backed: the derived group over block b (rows b BLOCK ..), kept while recently used."""
        key = (group, b)
        hit = self._blocks.get(key)
        if hit is not None:
            self._blocks.move_to_end(key)
            return hit
        lo, hi = b * BLOCK, min(len(self), (b + 1) * BLOCK)
        s = self._src
        rows = [np.asarray(s[k].rows(lo, hi)) for k in ("t", "q", "v", "multipliers")]
        held = s.get("inputs")
        outs = self._deriver((group,), *rows, None if held is None else np.asarray(held.rows(lo, hi)))
        block = {name: _from_outputs(name, outs) for name, (g, _, _) in DERIVED.items() if g == group}
        if group == "coordinates" and block["joint_coordinates"].shape[1]:
            prev, carry = self._unwrap_state(b)
            x = block["joint_coordinates"]
            x[:, :, 1] = unwrap_rows(x[:, :, 1], prev, carry)[0]
        self._blocks[key] = block
        while len(self._blocks) > 8:
            self._blocks.popitem(last=False)
        return block

    def _unwrap_state(self, b: int):
        """(raw rotation of the row before block b, the correction accumulated there): one pass over
        the file's joint coordinates the first time they are read."""
        if b == 0:
            return None, None
        if self._carries is None:
            states = [(None, None)]
            s = self._src
            for k in range(1, (len(self) + BLOCK - 1) // BLOCK):
                lo, hi = (k - 1) * BLOCK, k * BLOCK
                rows = [np.asarray(s[c].rows(lo, hi)) for c in ("t", "q", "v", "multipliers")]
                raw = _from_outputs("joint_coordinates", self._deriver(("coordinates",), *rows))[:, :, 1]
                prev, carry = states[-1]
                _, last = unwrap_rows(raw, prev, carry if carry is not None else np.zeros(raw.shape[1]))
                states.append((raw[-1].copy(), last))
            self._carries = states
        prev, carry = self._carries[b]
        return prev, carry

    def _derived_rows(self, name: str, lo: int, hi: int) -> np.ndarray:
        group = DERIVED[name][0]
        parts = []
        for b in range(lo // BLOCK, (hi - 1) // BLOCK + 1):
            x = self._derive_block(group, b)[name]
            parts.append(x[max(lo - b * BLOCK, 0):hi - b * BLOCK])
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def derived(self, *groups: str) -> "Result":
        """Compute these derived groups now (all: no argument) in one pass, in memory; returns self."""
        if self._store is None and self._deriver is not None:
            todo = [g for g in dict.fromkeys(groups or [g for g, _, _ in DERIVED.values()])
                    if any(gg == g and n not in self._src for n, (gg, _, _) in DERIVED.items())]
            if todo:
                self._derive_all(*todo)
        return self

    def in_memory(self) -> "Result":
        """This Result with every column in memory (a file-backed one read whole); self if it is."""
        if self._store is None:
            return self
        return self._with_columns({k: np.asarray(x) for k, x in self._src.items()})

    def _with_columns(self, cols: dict) -> "Result":
        new = Result.__new__(Result)
        new.__dict__.update(self.__dict__)
        new._store, new._src, new._lazy, new._blocks, new._carries = None, cols, {}, OrderedDict(), None
        new.stats, new.meta, new.energy = dict(self.stats), dict(self.meta), Energy(new)
        return new

    def take(self, idx) -> "Result":
        """A Result holding only the outputs ``idx`` (every column computed first: joint rotations
        are unwrapped over the whole run)."""
        full = self.in_memory().derived()
        idx = np.asarray(idx)
        return full._with_columns({k: np.asarray(x)[idx] for k, x in full._src.items()})

    def with_columns(self, **columns) -> "Result":
        """A Result in memory with some recorded columns (``t``, ``q``, ``v``, ``a``,
        ``multipliers``) replaced by arrays of the same shape; the columns derived from them
        (reactions, coordinates, energies...) are derived again when read, or gone for a Result
        without its model (one read from a CSV file)."""
        unknown = sorted(set(columns) - {"t", "q", "v", "a", "multipliers"})
        if unknown:
            raise TwinbodyError(f"with_columns: {', '.join(map(repr, unknown))} are not recorded columns; give t, q, "
                                "v, a or multipliers")
        full = self.in_memory()
        cols = {k: x for k, x in full._src.items() if k not in DERIVED}
        for k, x in columns.items():
            x = np.asarray(x, float)
            if x.shape != np.shape(cols[k]):
                raise TwinbodyError(f"with_columns: {k} has shape {x.shape}, the Result's {np.shape(cols[k])}")
            cols[k] = x
        return full._with_columns(cols)

    def close(self) -> None:
        """Close the file of a file-backed Result (its columns cannot be read after)."""
        if self._store is not None:
            self._store.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __getstate__(self):
        """Pickles carry every array (a file-backed Result is read whole, derived columns computed):
        the unpickled Result needs neither the file nor the model."""
        full = self.in_memory().derived()
        state = dict(full.__dict__)
        state.update(_deriver=None, _store=None, _lazy={}, _blocks=OrderedDict(), _carries=None)
        state["_src"] = {k: np.asarray(x) for k, x in full._src.items()}
        del state["energy"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.energy = Energy(self)

    # ---- views by name ---------------------------------------------------------------------------
    def _index(self, kind: str, name: str) -> int:
        try:
            return self.names[kind].index(name)
        except ValueError:
            one = {"bodies": "body", "joints": "joint", "springs": "spring", "drives": "drive"}[kind]
            raise TwinbodyError(f"no {one} named {name!r} in this result; {kind}: {self.names[kind]}") from None

    def body(self, name: str) -> BodyView:
        b = self._index("bodies", name)
        i, _, k, _ = self.body_layout[b]
        d = self.dim
        q, v, a = self.q, self.v, self.a
        if self.body_kinds[b] == "particle":
            return BodyView(_sub(q, (slice(i, i + d),)), None, _sub(v, (slice(k, k + d),)), None,
                            _sub(a, (slice(k, k + d),)), None, kind="particle")
        if self.dim == 3:
            return BodyView(_sub(q, (slice(i, i + 3),)), None, _sub(v, (slice(k, k + 3),)),
                            _sub(v, (slice(k + 3, k + 6),)), _sub(a, (slice(k, k + 3),)),
                            _sub(a, (slice(k + 3, k + 6),)), _sub(q, (slice(i + 3, i + 7),)))
        return BodyView(_sub(q, (slice(i, i + 2),)), _sub(q, (i + 2,)), _sub(v, (slice(k, k + 2),)), _sub(v, (k + 2,)),
                        _sub(a, (slice(k, k + 2),)), _sub(a, (k + 2,)))

    def joint(self, name: str) -> JointView:
        return JointView(self, self._index("joints", name))

    def spring(self, name: str) -> SpringView:
        s = self._index("springs", name)
        sv = self.spring_values
        return SpringView(*(_sub(sv, (s, k)) for k in range(4)))

    def drive(self, name: str) -> np.ndarray:
        """Value of a drive over time: a torque (N m), an actuator (N or N m), or the force (N) or
        torque (N m) a motion takes (on the joint's body2 along or about the axis, as an actuator's)."""
        return _sub(self.drive_values, (self._index("drives", name),))

    def power(self, name: str) -> np.ndarray:
        """Power of a drive over time (W): its value times the rate of what it drives (a torque: the
        body's rotation against its reaction body; an actuator or a motion: its joint coordinate)."""
        return _sub(self.drive_power, (self._index("drives", name),))

    @property
    def constraint_violation(self) -> np.ndarray:
        """(n,) largest position-level constraint violation over all joints (m)."""
        return self._worst(self.joint_violation)

    @property
    def velocity_violation(self) -> np.ndarray:
        """(n,) largest velocity-level constraint violation over all joints (m/s)."""
        return self._worst(self.joint_velocity_violation)

    def _worst(self, x):
        if not x.shape[1]:
            return np.zeros(len(self))
        return _combine(lambda a: a.max(axis=1), x) if isinstance(x, Column) else x.max(axis=1)

    def at(self, time: float) -> int:
        """Index of the output time nearest to ``time``."""
        t = self.t
        if not isinstance(t, Column):
            return int(np.argmin(np.abs(t - time)))
        lo, hi = 0, len(t)  # t increases: the first of the two nearest, as argmin takes it
        while lo < hi:
            mid = (lo + hi) // 2
            if t[mid] < time:
                lo = mid + 1
            else:
                hi = mid
        cands = [i for i in (lo - 1, lo) if 0 <= i < len(t)]
        return min(cands, key=lambda i: (abs(t[i] - time), i))

    def row_blocks(self, size: int = BLOCK):
        """(lo, hi) row ranges covering the Result: one for a Result in memory, blocks of a
        file-backed one (reductions over a run then hold one block at a time)."""
        n = len(self)
        if self._store is None:
            return [(0, n)]
        return [(lo, min(n, lo + size)) for lo in range(0, n, size)]

    def __repr__(self) -> str:
        t = self.t
        span = f"t = {t[0]:g}..{t[-1]:g} s" if len(t) else "no outputs"
        return (f"Result({self.meta.get('method') or self.meta.get('format')}, scene {self.meta.get('scene')!r}, "
                f"{len(t)} outputs {span}, cpu {self.stats.get('cpu_time', float('nan')):.4g} s"
                + (", file-backed" if self._store is not None else "") + ")")

    # ---- tables ----------------------------------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """Flat columns with units in their names (the CSV layout; a file-backed Result is read whole)."""
        self = self.in_memory()
        cols: dict[str, np.ndarray] = {"t [s]": self.t}
        xyz = "xyz"[:self.dim]
        for b in self.names["bodies"]:
            v = self.body(b)
            if v.kind == "particle":
                for k, c in enumerate(xyz):
                    cols[f"{b}.{c} [m]"] = v.position[:, k]
                for k, c in enumerate(xyz):
                    cols[f"{b}.v{c} [m/s]"] = v.velocity[:, k]
                for k, c in enumerate(xyz):
                    cols[f"{b}.a{c} [m/s^2]"] = v.acceleration[:, k]
                continue
            for k, c in enumerate(xyz):
                cols[f"{b}.{c} [m]"] = v.position[:, k]
            if self.dim == 2:
                cols[f"{b}.angle [rad]"] = v.angle
            else:
                for k in range(4):
                    cols[f"{b}.e{k} [-]"] = v.orientation[:, k]
            for k, c in enumerate(xyz):
                cols[f"{b}.v{c} [m/s]"] = v.velocity[:, k]
            if self.dim == 2:
                cols[f"{b}.angular_velocity [rad/s]"] = v.angular_velocity
            else:
                for k, c in enumerate(xyz):
                    cols[f"{b}.w{c} (body frame) [rad/s]"] = v.angular_velocity[:, k]
            for k, c in enumerate(xyz):
                cols[f"{b}.a{c} [m/s^2]"] = v.acceleration[:, k]
            if self.dim == 2:
                cols[f"{b}.angular_acceleration [rad/s^2]"] = v.angular_acceleration
        for j in self.names["joints"]:
            v = self.joint(j)
            for k, c in enumerate(xyz):
                cols[f"joint {j}.F{c} [N]"] = v.force[:, k]
            if self.dim == 3:
                for k, c in enumerate(xyz):
                    cols[f"joint {j}.M{c} [N m]"] = v.torque[:, k]
            else:  # planar: the moment about z (a revolute joint's is zero to rounding; a prismatic joint's is not)
                cols[f"joint {j}.Mz [N m]"] = v.torque
            types = self.names.get("joint_types") or ["revolute"] * len(self.names["joints"])
            for k, label in enumerate(COORDINATE_LABELS.get(types[self.names["joints"].index(j)], ())):
                cols[f"joint {j}.{label}"] = v.coordinates[:, k]
            cols[f"joint {j}.violation [m]"] = v.violation
        for s in self.names["springs"]:
            v = self.spring(s)
            cols[f"spring {s}.length [m]"] = v.length
            cols[f"spring {s}.force [N]"] = v.force
        for d in self.names["drives"]:
            cols[f"drive {d} [N or N m]"] = self.drive(d)
            cols[f"drive {d}.power [W]"] = self.power(d)
        e = self.energy
        cols["energy.kinetic [J]"], cols["energy.potential [J]"] = e.kinetic, e.potential
        cols["energy.work [J]"], cols["energy.dissipated [J]"] = e.work, e.dissipated
        cols["energy.penalty [J]"] = e.penalty
        cols["energy.total [J]"] = e.total
        cols["constraint_violation [m]"] = self.constraint_violation
        return cols

    def save(self, path: str | Path) -> Path:
        """Write to ``.h5`` (everything, with metadata) or ``.csv`` (the columns, units in names)."""
        path = Path(path)
        if path.suffix in (".h5", ".hdf5"):
            self.to_hdf5(path)
        elif path.suffix == ".csv":
            self.to_csv(path)
        else:
            raise TwinbodyError(f"unknown output format {path.suffix!r} for {path}: use .h5 or .csv")
        return path

    def to_csv(self, path: str | Path) -> None:
        cols = self.columns()
        tmp = Path(str(path) + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in np.column_stack(list(cols.values())):
                w.writerow([repr(float(x)) for x in row])
        tmp.replace(path)

    def to_hdf5(self, path: str | Path) -> None:
        """Every column (derived ones computed; a file-backed Result block by block) and the
        metadata, in a file that h5py (or any HDF5 reader) opens as it is."""
        import h5py

        from .stream import meta_json

        tmp = Path(str(path) + ".tmp")
        with h5py.File(tmp, "w") as f:
            keys = self._ARRAYS + tuple("energy/" + e for e in ENERGY_KEYS)
            for k in keys + (("inputs",) if "inputs" in self._src else ()):
                x = self._col(k)
                if isinstance(x, Column):
                    d = f.create_dataset(k, shape=x.shape, dtype="f8")
                    for lo, block in x.blocks():
                        d[lo:lo + len(block)] = block
                else:
                    f.create_dataset(k, data=np.asarray(x))
            for k, val in layout_attrs(self.names, self.joint_rows, self.body_layout, self.body_kinds,
                                       self.dim).items():
                f.attrs[k] = val
            f.attrs["stats"] = json.dumps(_jsonable(self.stats))
            f.attrs["meta"] = meta_json(f, self.meta)
        tmp.replace(path)

    @classmethod
    def open(cls, path: str | Path) -> "Result":
        """A Result that reads its columns from an HDF5 results file when they are indexed (the
        file stays open until :meth:`close`); also a file a run is still writing (the rows on
        disk when opened: ``Result.open`` again sees more). Derived columns the file does not hold
        are computed from its rows through the scene it records."""
        from .stream import FileStore

        store = FileStore(path)
        derive = None
        if any(k not in store.columns for k in DERIVED) and store.meta.get("scene_toml"):
            derive = Deriver(recipe=(store.meta["scene_toml"], store.meta.get("model_options") or {}))
        return cls(t=None, q=None, v=None, a=None, multipliers=None, work=None, dissipated=None,
                   names=store.attrs["names"], joint_rows=store.attrs["joint_rows"], stats=store.stats,
                   meta=store.meta, body_layout=store.attrs.get("body_layout"),
                   body_kinds=store.attrs.get("body_kinds"), dim=store.attrs.get("dim"), derive=derive, store=store)

    @classmethod
    def load(cls, path: str | Path) -> "Result":
        """Read a Result back into memory: an .h5 file (finished, or streamed and partial: the
        outputs on disk) or a .csv file (what its columns hold: :meth:`from_csv`)."""
        if Path(path).suffix == ".csv":
            return cls.from_csv(path)
        with cls.open(path) as lazy:
            res = lazy.in_memory()
        c = res._src.get("joint_coordinates")
        if c is not None and len(c):  # files of earlier versions unwrapped chunk by chunk
            c = c.copy()
            c[:, :, 1] = unwrap_rows(c[:, :, 1])[0]
            res._src["joint_coordinates"] = c
        return res

    # the columns a body may have in a CSV file (Result.columns), by suffix
    _BODY_COLUMNS = {"x [m]": ("q", 0), "y [m]": ("q", 1), "z [m]": ("q", 2), "angle [rad]": ("q", 2),
                     **{f"e{k} [-]": ("q", 3 + k) for k in range(4)},
                     "vx [m/s]": ("v", 0), "vy [m/s]": ("v", 1), "vz [m/s]": ("v", 2),
                     "angular_velocity [rad/s]": ("v", 2),
                     **{f"w{c} (body frame) [rad/s]": ("v", 3 + k) for k, c in enumerate("xyz")},
                     "ax [m/s^2]": ("a", 0), "ay [m/s^2]": ("a", 1), "az [m/s^2]": ("a", 2),
                     "angular_acceleration [rad/s^2]": ("a", 2)}
    CSV_MISSING = ("multipliers", "velocity_violation", "joint coordinate rates", "actuator loads",
                   "spring rates and free lengths", "spatial angular accelerations", "stats")

    @classmethod
    def from_csv(cls, path: str | Path) -> "Result":
        """A Result from a CSV file that :meth:`save` wrote: the motion, reactions, joint
        coordinates and violations, spring lengths and forces, drives and energies it holds. What a
        CSV does not carry (``CSV_MISSING``) is NaN (multipliers: no rows) and listed in
        ``meta["not_in_csv"]``; joint types come from the coordinate columns (cylindrical,
        revolute, prismatic, else "unknown"). The .h5 file keeps everything."""
        try:
            with open(path, newline="") as f:
                header = next(csv.reader(f))
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, StopIteration, ValueError) as e:
            raise TwinbodyError(f"cannot read results file {path}: {e}") from None
        col = {name: data[:, i] for i, name in enumerate(header)}
        if "t [s]" not in col:
            raise TwinbodyError(f"{path} is not a twinbody results file (no 't [s]' column)")
        n = len(data)
        nan = lambda *shape: np.full((n, *shape), np.nan)  # noqa: E731
        rest = ("joint ", "spring ", "drive ", "energy.", "constraint_violation")
        bodies = []
        for name in header[1:]:
            if name.startswith(rest):
                break
            b = name.rsplit(".", 2)[0] if name.endswith(" (body frame) [rad/s]") else name.rsplit(".", 1)[0]
            if b not in bodies:
                bodies.append(b)
        dim = 3 if any(f"{b}.z [m]" in col for b in bodies) else 2
        kinds, layout, q, v, a = [], [], [], [], []
        for b in bodies:
            rigid = f"{b}.angle [rad]" in col or f"{b}.e0 [-]" in col
            nq, nv = (7, 6) if rigid and dim == 3 else (3, 3) if rigid else (dim, dim)
            blocks = {"q": nan(nq), "v": nan(nv), "a": nan(nv)}
            for suffix, (which, k) in cls._BODY_COLUMNS.items():
                if f"{b}.{suffix}" in col and k < blocks[which].shape[1]:
                    blocks[which][:, k] = col[f"{b}.{suffix}"]
            layout.append((sum(x.shape[1] for x in q), nq, sum(x.shape[1] for x in v), nv))
            kinds.append("rigid" if rigid else "particle")
            q.append(blocks["q"]), v.append(blocks["v"]), a.append(blocks["a"])
        xyz = "xyz"[:dim]
        joints = [h[len("joint "):-len(".Fx [N]")] for h in header if h.startswith("joint ") and h.endswith(".Fx [N]")]
        force = np.stack([np.column_stack([col[f"joint {j}.F{c} [N]"] for c in xyz]) for j in joints], axis=1) \
            if joints else np.zeros((n, 0, dim))
        mz = ("xyz" if dim == 3 else "z")
        torque = (np.stack([np.column_stack([col[f"joint {j}.M{c} [N m]"] for c in mz]) for j in joints], axis=1)
                  if joints else np.zeros((n, 0, 3 if dim == 3 else 1)))
        coords, types = nan(len(joints), 4), []
        for i, j in enumerate(joints):
            # the joint type whose coordinate labels the file has (none, or several alike: "unknown")
            found = [kw for kw, labels in COORDINATE_LABELS.items()
                     if labels and all(f"joint {j}.{label}" in col for label in labels)]
            found = [kw for kw in found if len(COORDINATE_LABELS[kw]) == max(len(COORDINATE_LABELS[k]) for k in found)]
            kw = found[0] if len(found) == 1 else "unknown"
            for slot, label in zip(JOINT_COORDINATES.get(kw, ()), COORDINATE_LABELS.get(kw, ())):
                coords[:, i, slot] = col[f"joint {j}.{label}"]
            types.append(kw)
        springs = [h[len("spring "):-len(".length [m]")] for h in header if h.startswith("spring ") and h.endswith(".length [m]")]
        sv = nan(len(springs), 4)
        for i, sname in enumerate(springs):
            sv[:, i, 0], sv[:, i, 2] = col[f"spring {sname}.length [m]"], col[f"spring {sname}.force [N]"]
        drives = [h[len("drive "):-len(" [N or N m]")] for h in header if h.startswith("drive ") and h.endswith(" [N or N m]")]
        power = [f"drive {d}.power [W]" for d in drives]
        energy = {k: col[f"energy.{k} [J]"] for k in ("kinetic", "potential", "work", "dissipated", "penalty")}
        outputs = {"reaction_force": force, "reaction_torque": torque, "actuator_force": nan(len(joints), dim),
                   "actuator_torque": nan(*((len(joints), 3) if dim == 3 else (len(joints), 1))),
                   "coordinates": coords,
                   "violation": np.column_stack([col[f"joint {j}.violation [m]"] for j in joints]) if joints
                   else np.zeros((n, 0)),
                   "velocity_violation": nan(len(joints)), "spring": sv,
                   "drive": np.column_stack([col[f"drive {d} [N or N m]"] for d in drives]) if drives else np.zeros((n, 0)),
                   "drive_power": np.column_stack([col[p] if p in col else np.full(n, np.nan) for p in power])
                   if drives else np.zeros((n, 0)),
                   "energy": np.column_stack([energy["kinetic"], energy["potential"]])}
        stack = lambda xs: np.concatenate(xs, axis=1) if xs else np.zeros((n, 0))  # noqa: E731
        return cls(t=col["t [s]"], q=stack(q), v=stack(v), a=stack(a), multipliers=np.zeros((n, 0)), outputs=outputs,
                   work=energy["work"], dissipated=energy["dissipated"],
                   names=dict(bodies=bodies, joints=joints, springs=springs, drives=drives, joint_types=types),
                   joint_rows=[(0, 0)] * len(joints), stats={},
                   meta=dict(format="csv", file=str(path), not_in_csv=list(cls.CSV_MISSING)),
                   penalty_energy=energy["penalty"], body_layout=layout, body_kinds=kinds)


def scene_meta(cs) -> dict:
    """What every Result's meta says about the compiled scene that ran (both solvers): name, hash,
    TOML, version, provenance, and for an imported model its joints' coordinates (Result.joint)."""
    from . import __version__
    from .provenance import provenance

    meta = dict(scene=cs.scene.name, scene_hash=cs.scene_hash, scene_toml=cs.scene_toml, version=__version__,
                provenance=provenance())
    if cs.scene.joint_space is not None:
        meta["joint_coordinates"] = cs.scene.joint_space.coordinate_meta()
    return meta


def layout_attrs(names: dict, joint_rows, body_layout, body_kinds, dim: int) -> dict:
    """The HDF5 attributes that describe a results file's columns (names, layout, units)."""
    return {"names": json.dumps(names), "joint_rows": json.dumps([list(r) for r in joint_rows]),
            "body_layout": json.dumps([list(r) for r in body_layout]), "body_kinds": json.dumps(list(body_kinds)),
            "dim": int(dim), "units": json.dumps(UNITS)}


def _jsonable(x: Any, nonfinite_to_none: bool = False) -> Any:
    """Plain JSON types for metadata (numpy arrays and scalars converted); with
    ``nonfinite_to_none`` non-finite float scalars become null (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v, nonfinite_to_none) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v, nonfinite_to_none) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        x = x.item()
    if nonfinite_to_none and isinstance(x, float) and not math.isfinite(x):
        return None
    return x
