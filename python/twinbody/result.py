"""The Result both solution paths return: arrays over the output times, the views of one body,
joint or spring, the energies (its files: resultfile.py; file-backed and derived columns: columns.py).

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

import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import columns as _columns
from .columns import DERIVED, Column, Deriver, _combine, _from_outputs, _sub, unwrap_rows
from .errors import TwinbodyError
from .scenes.elements import BODY_SIZES, JOINT_COORDINATES
from .resultfile import csv_columns, load_file, open_file, read_csv, write_csv, write_hdf5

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
            for name in DERIVED if outputs else ():
                x = _from_outputs(name, outputs)
                if x is not None:
                    cols[name] = x
            if "joint_coordinates" in cols and len(cols["joint_coordinates"]):
                c = cols["joint_coordinates"].copy()
                c[:, :, 1] = unwrap_rows(c[:, :, 1])[0]
                cols["joint_coordinates"] = c
        else:
            cols = dict(store.columns)
        self._src = cols
        # what the solver recorded (or the file holds): Result.save writes these; the rest it derives
        self._recorded = tuple(cols)
        self.names = {k: list(v) for k, v in names.items()}
        nb = len(self.names.get("bodies", []))
        if dim is None:
            rf = cols.get("reaction_force")
            dim = rf.shape[2] if rf is not None and rf.ndim == 3 else 2
        self.dim = int(dim)
        if body_layout is None:  # every body rigid: the fixed layout of the dimension
            nq, nv = BODY_SIZES["rigid", self.dim]
            body_layout = [(nq * b, nq, nv * b, nv) for b in range(nb)]
        # (iq, nq, iv, nv) per body: its coordinates in q, its velocities in v
        self.body_layout = [tuple(map(int, r)) for r in body_layout]
        self.body_kinds = list(body_kinds) if body_kinds is not None else ["rigid"] * nb
        self.joint_rows = [tuple(r) for r in joint_rows]
        self.stats = dict(stats)
        self.meta = dict(meta)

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
        """File-backed: the derived group over block b (rows b _columns.BLOCK ..), kept while recently used."""
        key = (group, b)
        hit = self._blocks.get(key)
        if hit is not None:
            self._blocks.move_to_end(key)
            return hit
        lo, hi = b * _columns.BLOCK, min(len(self), (b + 1) * _columns.BLOCK)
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
            for k in range(1, (len(self) + _columns.BLOCK - 1) // _columns.BLOCK):
                lo, hi = (k - 1) * _columns.BLOCK, k * _columns.BLOCK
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
        for b in range(lo // _columns.BLOCK, (hi - 1) // _columns.BLOCK + 1):
            x = self._derive_block(group, b)[name]
            parts.append(x[max(lo - b * _columns.BLOCK, 0):hi - b * _columns.BLOCK])
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def derived(self, *groups: str) -> "Result":
        """Compute these derived groups now (all: no argument) in one pass, in memory; returns self."""
        if self._store is None and self._deriver is not None:
            missing = {g for n, (g, _, _) in DERIVED.items() if n not in self._src}  # groups with a column to derive
            todo = [g for g in dict.fromkeys(groups or [g for g, _, _ in DERIVED.values()]) if g in missing]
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
        new.stats, new.meta = dict(self.stats), dict(self.meta)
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
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def energy(self) -> Energy:
        """The energies (J, over the output times), read when asked for. (Made at each access: an
        Energy kept on the Result would be a reference cycle, the Result's buffers held until the
        cyclic collector runs.)"""
        return Energy(self)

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

    def row_blocks(self, size: int = _columns.BLOCK):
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
        return csv_columns(self)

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
        write_csv(self, path)

    def to_hdf5(self, path: str | Path) -> None:
        """Every column (derived ones computed; a file-backed Result block by block) and the
        metadata, in a file that h5py (or any HDF5 reader) opens as it is."""
        write_hdf5(self, path)

    @classmethod
    def open(cls, path: str | Path) -> "Result":
        """A Result that reads its columns from an HDF5 results file when they are indexed (the
        file stays open until :meth:`close`); also a file a run is still writing (the rows on
        disk when opened: ``Result.open`` again sees more). Derived columns the file does not hold
        are computed from its rows through the scene it records."""
        return open_file(cls, path)

    @classmethod
    def load(cls, path: str | Path) -> "Result":
        """Read a Result back into memory: an .h5 file (finished, or streamed and partial: the
        outputs on disk) or a .csv file (what its columns hold: :meth:`from_csv`)."""
        return load_file(cls, path)

    @classmethod
    def from_csv(cls, path: str | Path) -> "Result":
        """A Result from a CSV file that :meth:`save` wrote: the motion, reactions, joint
        coordinates and violations, spring lengths and forces, drives and energies it holds. What a
        CSV does not carry (``CSV_MISSING``) is NaN (multipliers: no rows) and listed in
        ``meta["not_in_csv"]``; joint types come from the coordinate columns (cylindrical,
        revolute, prismatic, else "unknown"). The .h5 file keeps everything."""
        return read_csv(cls, path)


def status(path) -> dict:
    """What a results file says right now (also while a run writes it): status, simulated time
    reached, outputs on disk, the latest values, the error, the scene and method."""
    with Result.open(path) as res:
        n = len(res)
        out = dict(path=str(path), status=res.meta.get("status", "?"), scene=res.meta.get("scene"),
                   method=res.meta.get("method"), t_end=res.meta.get("t_end"), outputs=n,
                   time=float(res.t[n - 1]) if n else None, error=res.meta.get("error"), latest={})
        if n:
            for b in res.names["bodies"]:
                view = res.body(b)
                out["latest"][f"{b}.position [m]"] = np.asarray(view.position[n - 1]).tolist()
                if view.angle is not None:
                    out["latest"][f"{b}.angle [rad]"] = float(view.angle[n - 1])
            e = res.energy
            for k in ("kinetic", "potential", "work", "dissipated"):
                out["latest"][f"energy.{k} [J]"] = float(getattr(e, k)[n - 1])
    return out
