"""The Result both solution paths return, and its HDF5 and CSV files.

Everything is an array over the output times ``t`` (n,). Reaction forces are the force the joint's
first body (or the ground) exerts on its second body at the joint point, world frame; spring
tension is positive when the spring pulls its ends together. Units are SI and every CSV column
names its unit.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import TwinbodyError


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


@dataclass
class JointView:
    force: np.ndarray        # (n, dim) N: constraint reaction of body1 (or ground) on body2 at the joint point, world
    torque: np.ndarray       # planar (n,), spatial (n, 3) N m: its moment about the joint point, world
    violation: np.ndarray    # (n,) max |C| of the joint's rows (m)
    velocity_violation: np.ndarray  # (n,) max |dC/dt| (m/s)
    multipliers: np.ndarray  # (n, rows) raw multipliers (MBD) or penalty forces (FE)
    coordinates: np.ndarray  # (n, k) relative coordinates along/about the axis (m, rad; rotation unwrapped)
    coordinate_rates: np.ndarray  # (n, k) their rates
    actuator_force: np.ndarray   # like force: the actuators acting across the joint, body1 on body2
    actuator_torque: np.ndarray  # like torque

    @property
    def total_force(self) -> np.ndarray:
        """Constraint reaction plus actuator force: the whole load body1 puts on body2 through the joint."""
        return self.force + self.actuator_force

    @property
    def total_torque(self) -> np.ndarray:
        return self.torque + self.actuator_torque


# which joint coordinates each joint type has: indices into (translation, rotation)
JOINT_COORDINATES = {"revolute": (1,), "cylindrical": (0, 1), "prismatic": (0,), "spherical": (), "fixed": (),
                     "distance": ()}
_COORDINATE = {0: "translation [m]", 1: "rotation [rad]"}  # their CSV columns


@dataclass
class SpringView:
    length: np.ndarray   # (n,) m
    rate: np.ndarray     # (n,) m/s
    force: np.ndarray    # (n,) N, tension positive
    free_length: np.ndarray  # (n,) m


@dataclass
class Energy:
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray       # work done by the drives since t0
    dissipated: np.ndarray  # energy dissipated by dampers (and penalty dampers) since t0
    penalty: np.ndarray | None = None  # energy stored in penalty springs (FE path; zero on the MBD path)

    def __post_init__(self):
        if self.penalty is None:
            self.penalty = np.zeros_like(self.kinetic)

    @property
    def total(self) -> np.ndarray:
        """Kinetic + potential (springs, gravity) + penalty energy (J)."""
        return self.kinetic + self.potential + self.penalty

    @property
    def balance(self) -> np.ndarray:
        """total - work + dissipated: constant in an exact solution (J)."""
        return self.total - self.work + self.dissipated


class Result:
    """Outputs of one run (either path). See the module docstring for conventions."""

    def __init__(self, *, t, q, v, a, multipliers, outputs: dict, work, dissipated, names: dict,
                 joint_rows, stats: dict, meta: dict, penalty_energy=None, body_layout=None, body_kinds=None):
        self.t = np.asarray(t, float)
        self.q = np.asarray(q, float)
        self.v = np.asarray(v, float)
        self.a = np.asarray(a, float)
        self.multipliers = np.asarray(multipliers, float)
        self.reaction_force = outputs["reaction_force"]
        self.dim = self.reaction_force.shape[2] if self.reaction_force.ndim == 3 else 2
        squeeze = (lambda a: a[..., 0] if a.ndim == 3 and a.shape[2] == 1 else a)
        self.reaction_torque = squeeze(np.asarray(outputs["reaction_torque"]))
        n, nj = self.reaction_force.shape[:2]
        self.actuator_force = outputs.get("actuator_force", np.zeros_like(self.reaction_force))
        self.actuator_torque = squeeze(np.asarray(outputs.get("actuator_torque", np.zeros_like(self.reaction_torque))))
        self.joint_coordinates = np.asarray(outputs.get("coordinates", np.zeros((n, nj, 4))), float).copy()
        if len(self.joint_coordinates):
            self.joint_coordinates[:, :, 1] = np.unwrap(self.joint_coordinates[:, :, 1], axis=0)
        self.joint_violation = outputs["violation"]
        self.joint_velocity_violation = outputs["velocity_violation"]
        self.spring_values = outputs["spring"]
        self.drive_values = outputs["drive"]
        self.drive_power = np.asarray(outputs.get("drive_power", np.zeros_like(self.drive_values)), float)
        en = outputs["energy"]
        self.energy = Energy(en[:, 0], en[:, 1], np.asarray(work, float), np.asarray(dissipated, float),
                             None if penalty_energy is None else np.asarray(penalty_energy, float))
        self.names = {k: list(v) for k, v in names.items()}
        nb = len(self.names.get("bodies", []))
        if body_layout is None:  # every body rigid: the fixed layout of the dimension
            nq, nv = (7, 6) if self.dim == 3 else (3, 3)
            body_layout = [(nq * b, nq, nv * b, nv) for b in range(nb)]
        # (iq, nq, iv, nv) per body: its coordinates in q, its velocities in v
        self.body_layout = [tuple(int(x) for x in r) for r in body_layout]
        self.body_kinds = list(body_kinds) if body_kinds is not None else ["rigid"] * nb
        self.joint_rows = [tuple(r) for r in joint_rows]
        self.stats = dict(stats)
        self.meta = dict(meta)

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
        if self.body_kinds[b] == "particle":
            return BodyView(self.q[:, i:i + d], None, self.v[:, k:k + d], None, self.a[:, k:k + d], None,
                            kind="particle")
        if self.dim == 3:
            return BodyView(self.q[:, i:i + 3], None, self.v[:, k:k + 3], self.v[:, k + 3:k + 6],
                            self.a[:, k:k + 3], self.a[:, k + 3:k + 6], self.q[:, i + 3:i + 7])
        return BodyView(self.q[:, i:i + 2], self.q[:, i + 2], self.v[:, k:k + 2], self.v[:, k + 2],
                        self.a[:, k:k + 2], self.a[:, k + 2])

    def joint(self, name: str) -> JointView:
        j = self._index("joints", name)
        r0, n = self.joint_rows[j]
        types = self.names.get("joint_types") or ["revolute"] * len(self.names["joints"])
        idx = list(JOINT_COORDINATES.get(types[j], ()))
        c = self.joint_coordinates[:, j]
        model = self.meta.get("joint_coordinates", {}).get(name)
        if model is not None and len(c):  # an imported model's joint: in the file's coordinates
            c = c.copy()
            off, start = model["offset"], model["start"]
            c[:, 0] += off[0]
            c[:, 1] += off[1]
            c[:, 1] += 2 * math.pi * round((start[1] - c[0, 1]) / (2 * math.pi))  # the branch it starts on
        return JointView(self.reaction_force[:, j], self.reaction_torque[:, j], self.joint_violation[:, j],
                         self.joint_velocity_violation[:, j], self.multipliers[:, r0:r0 + n],
                         c[:, idx], c[:, [2 + i for i in idx]], self.actuator_force[:, j], self.actuator_torque[:, j])

    def spring(self, name: str) -> SpringView:
        s = self._index("springs", name)
        sv = self.spring_values[:, s]
        return SpringView(sv[:, 0], sv[:, 1], sv[:, 2], sv[:, 3])

    def drive(self, name: str) -> np.ndarray:
        """Value of a drive over time: a torque (N m), an actuator (N or N m), or the force (N) or
        torque (N m) a motion takes (on the joint's body2 along or about the axis, as an actuator's)."""
        return self.drive_values[:, self._index("drives", name)]

    def power(self, name: str) -> np.ndarray:
        """Power of a drive over time (W): its value times the rate of what it drives (a torque: the
        body's rotation against its reaction body; an actuator or a motion: its joint coordinate)."""
        return self.drive_power[:, self._index("drives", name)]

    @property
    def constraint_violation(self) -> np.ndarray:
        """(n,) largest position-level constraint violation over all joints (m)."""
        return self.joint_violation.max(axis=1) if self.joint_violation.shape[1] else np.zeros(len(self.t))

    @property
    def velocity_violation(self) -> np.ndarray:
        """(n,) largest velocity-level constraint violation over all joints (m/s)."""
        vv = self.joint_velocity_violation
        return vv.max(axis=1) if vv.shape[1] else np.zeros(len(self.t))

    def at(self, time: float) -> int:
        """Index of the output time nearest to ``time``."""
        return int(np.argmin(np.abs(self.t - time)))

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        return (f"Result({self.meta.get('method') or self.meta.get('format')}, scene {self.meta.get('scene')!r}, {len(self.t)} outputs "
                f"t = {self.t[0]:g}..{self.t[-1]:g} s, cpu {self.stats.get('cpu_time', float('nan')):.4g} s)")

    # ---- tables ----------------------------------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """Flat columns with units in their names (the CSV layout)."""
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
            for k, c in enumerate(JOINT_COORDINATES.get(types[self.names["joints"].index(j)], ())):
                cols[f"joint {j}.{_COORDINATE[c]}"] = v.coordinates[:, k]
            cols[f"joint {j}.violation [m]"] = v.violation
        for s in self.names["springs"]:
            v = self.spring(s)
            cols[f"spring {s}.length [m]"] = v.length
            cols[f"spring {s}.force [N]"] = v.force
        for d in self.names["drives"]:
            cols[f"drive {d} [N or N m]"] = self.drive(d)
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

    _ARRAYS = ("t", "q", "v", "a", "multipliers", "reaction_force", "reaction_torque", "joint_violation",
               "joint_velocity_violation", "spring_values", "drive_values", "actuator_force", "actuator_torque",
               "joint_coordinates", "drive_power")

    def to_hdf5(self, path: str | Path) -> None:
        import h5py

        tmp = Path(str(path) + ".tmp")
        with h5py.File(tmp, "w") as f:
            for k in self._ARRAYS:
                f.create_dataset(k, data=getattr(self, k))
            g = f.create_group("energy")
            for k in ("kinetic", "potential", "work", "dissipated", "penalty"):
                g.create_dataset(k, data=getattr(self.energy, k))
            f.attrs["names"] = json.dumps(self.names)
            f.attrs["joint_rows"] = json.dumps(self.joint_rows)
            f.attrs["body_layout"] = json.dumps(self.body_layout)
            f.attrs["body_kinds"] = json.dumps(self.body_kinds)
            f.attrs["stats"] = json.dumps(_jsonable(self.stats))
            f.attrs["meta"] = json.dumps(_jsonable(self.meta))
            f.attrs["units"] = json.dumps({"t": "s", "q": "m, rad", "v": "m/s, rad/s", "a": "m/s^2, rad/s^2",
                                           "reaction_force": "N", "reaction_torque": "N m",
                                           "joint_violation": "m", "spring_values": "m, m/s, N, m",
                                           "drive_values": "N m", "energy": "J"})
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> "Result":
        """Read a Result back: an .h5 file (everything, finished or streamed and partial) or a .csv
        file (what its columns hold: :meth:`from_csv`)."""
        import h5py

        if Path(path).suffix == ".csv":
            return cls.from_csv(path)
        try:
            f = h5py.File(path, "r")
        except OSError as e:
            raise TwinbodyError(f"cannot read results file {path}: {e}") from None
        with f:
            # a streamed file (twinbody.stream) counts its complete outputs in attrs["rows"]: a file
            # read after a kill holds exactly those (and its meta says status "running")
            n = int(f.attrs["rows"]) if "rows" in f.attrs else None
            arr = {k: f[k][:n] for k in cls._ARRAYS if k in f}  # (files before drive_power lack it)
            en = {k: f["energy"][k][:n] for k in ("kinetic", "potential", "work", "dissipated", "penalty")}
            names = json.loads(f.attrs["names"])
            rows = json.loads(f.attrs["joint_rows"])
            stats = json.loads(f.attrs["stats"])
            meta = json.loads(f.attrs["meta"])
            layout = json.loads(f.attrs["body_layout"]) if "body_layout" in f.attrs else None
            kinds = json.loads(f.attrs["body_kinds"]) if "body_kinds" in f.attrs else None
        outputs = {"reaction_force": arr["reaction_force"], "reaction_torque": arr["reaction_torque"],
                   "actuator_force": arr["actuator_force"], "actuator_torque": arr["actuator_torque"],
                   "coordinates": arr["joint_coordinates"],
                   "violation": arr["joint_violation"], "velocity_violation": arr["joint_velocity_violation"],
                   "spring": arr["spring_values"], "drive": arr["drive_values"],
                   **({"drive_power": arr["drive_power"]} if "drive_power" in arr else {}),
                   "energy": np.column_stack([en["kinetic"], en["potential"]])}
        return cls(t=arr["t"], q=arr["q"], v=arr["v"], a=arr["a"], multipliers=arr["multipliers"],
                   outputs=outputs, work=en["work"], dissipated=en["dissipated"], names=names,
                   joint_rows=rows, stats=stats, meta=meta, penalty_energy=en["penalty"], body_layout=layout,
                   body_kinds=kinds)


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
            have = [c for c, label in _COORDINATE.items() if f"joint {j}.{label}" in col]
            for c in have:
                coords[:, i, c] = col[f"joint {j}.{_COORDINATE[c]}"]
            types.append({(0, 1): "cylindrical", (1,): "revolute", (0,): "prismatic"}.get(tuple(have), "unknown"))
        springs = [h[len("spring "):-len(".length [m]")] for h in header if h.startswith("spring ") and h.endswith(".length [m]")]
        sv = nan(len(springs), 4)
        for i, sname in enumerate(springs):
            sv[:, i, 0], sv[:, i, 2] = col[f"spring {sname}.length [m]"], col[f"spring {sname}.force [N]"]
        drives = [h[len("drive "):-len(" [N or N m]")] for h in header if h.startswith("drive ")]
        energy = {k: col[f"energy.{k} [J]"] for k in ("kinetic", "potential", "work", "dissipated", "penalty")}
        outputs = {"reaction_force": force, "reaction_torque": torque, "actuator_force": nan(len(joints), dim),
                   "actuator_torque": nan(*((len(joints), 3) if dim == 3 else (len(joints), 1))),
                   "coordinates": coords,
                   "violation": np.column_stack([col[f"joint {j}.violation [m]"] for j in joints]) if joints
                   else np.zeros((n, 0)),
                   "velocity_violation": nan(len(joints)), "spring": sv,
                   "drive": np.column_stack([col[f"drive {d} [N or N m]"] for d in drives]) if drives else np.zeros((n, 0)),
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
