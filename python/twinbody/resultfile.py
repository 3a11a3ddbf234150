"""A Result's files: HDF5 (every column and the metadata, one file h5py opens as it is; the file a
run streams, stream.py, reads the same) and CSV (the columns with their units in the names), both
ways; the layout attributes and the scene metadata a results file records."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .columns import BLOCK, DERIVED, UNITS, Column, Deriver, unwrap_rows
from .errors import TwinbodyError
from .scenes.elements import BODY_SIZES, COORDINATE_LABELS, JOINT_COORDINATES, JOINT_FIELDS
from .stream import FileStore, Sink

# the columns a body may have in a CSV file (csv_columns), by suffix
_BODY_COLUMNS = {"x [m]": ("q", 0), "y [m]": ("q", 1), "z [m]": ("q", 2), "angle [rad]": ("q", 2),
                 **{f"e{k} [-]": ("q", 3 + k) for k in range(4)},
                 "vx [m/s]": ("v", 0), "vy [m/s]": ("v", 1), "vz [m/s]": ("v", 2),
                 "angular_velocity [rad/s]": ("v", 2),
                 **{f"w{c} (body frame) [rad/s]": ("v", 3 + k) for k, c in enumerate("xyz")},
                 "ax [m/s^2]": ("a", 0), "ay [m/s^2]": ("a", 1), "az [m/s^2]": ("a", 2),
                 "angular_acceleration [rad/s^2]": ("a", 2)}
CSV_MISSING = ("multipliers", "velocity_violation", "joint coordinate rates", "actuator loads",
               "spring rates and free lengths", "spatial angular accelerations", "stats")


def csv_columns(res) -> dict[str, np.ndarray]:
    """Flat columns with units in their names (the CSV layout; a file-backed Result is read whole)."""
    res = res.in_memory()
    cols: dict[str, np.ndarray] = {"t [s]": res.t}
    xyz = "xyz"[:res.dim]
    for b in res.names["bodies"]:
        v = res.body(b)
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
        if res.dim == 2:
            cols[f"{b}.angle [rad]"] = v.angle
        else:
            for k in range(4):
                cols[f"{b}.e{k} [-]"] = v.orientation[:, k]
        for k, c in enumerate(xyz):
            cols[f"{b}.v{c} [m/s]"] = v.velocity[:, k]
        if res.dim == 2:
            cols[f"{b}.angular_velocity [rad/s]"] = v.angular_velocity
        else:
            for k, c in enumerate(xyz):
                cols[f"{b}.w{c} (body frame) [rad/s]"] = v.angular_velocity[:, k]
        for k, c in enumerate(xyz):
            cols[f"{b}.a{c} [m/s^2]"] = v.acceleration[:, k]
        if res.dim == 2:
            cols[f"{b}.angular_acceleration [rad/s^2]"] = v.angular_acceleration
    for j in res.names["joints"]:
        v = res.joint(j)
        for k, c in enumerate(xyz):
            cols[f"joint {j}.F{c} [N]"] = v.force[:, k]
        if res.dim == 3:
            for k, c in enumerate(xyz):
                cols[f"joint {j}.M{c} [N m]"] = v.torque[:, k]
        else:  # planar: the moment about z (a revolute joint's is zero to rounding; a prismatic joint's is not)
            cols[f"joint {j}.Mz [N m]"] = v.torque
        types = res.names.get("joint_types") or ["revolute"] * len(res.names["joints"])
        for k, label in enumerate(COORDINATE_LABELS.get(types[res.names["joints"].index(j)], ())):
            cols[f"joint {j}.{label}"] = v.coordinates[:, k]
        cols[f"joint {j}.violation [m]"] = v.violation
    for s in res.names["springs"]:
        v = res.spring(s)
        cols[f"spring {s}.length [m]"] = v.length
        cols[f"spring {s}.force [N]"] = v.force
    for d in res.names["drives"]:
        cols[f"drive {d} [N or N m]"] = res.drive(d)
        cols[f"drive {d}.power [W]"] = res.power(d)
    e = res.energy
    cols["energy.kinetic [J]"], cols["energy.potential [J]"] = e.kinetic, e.potential
    cols["energy.work [J]"], cols["energy.dissipated [J]"] = e.work, e.dissipated
    cols["energy.penalty [J]"] = e.penalty
    cols["energy.total [J]"] = e.total
    cols["constraint_violation [m]"] = res.constraint_violation
    return cols


def write_csv(res, path: str | Path) -> None:
    cols = res.columns()
    tmp = Path(str(path) + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for row in np.column_stack(list(cols.values())):
            w.writerow([repr(float(x)) for x in row])
    tmp.replace(path)


def write_hdf5(res, path: str | Path) -> None:
    """The file a streamed run leaves (stream.Sink, written once here): the columns the solver
    recorded (columns.STORED; the FE path's penalty deflections), the layout attributes and the
    metadata; the derived columns are derived from them when the file is read, through the scene
    its meta records. A Result that records no scene (one read from a CSV file) keeps the derived
    columns it holds as datasets of their own. A file-backed Result is copied block by block."""
    path = Path(path)
    keep = [k for k in res._recorded if k in res._src]
    if not res.meta.get("scene_toml"):
        keep += [k for k in DERIVED if k in res._src and k not in keep]
    cols = {k: res._col(k) for k in keep}
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    sink = Sink(tmp, streamed=False)
    try:
        sink.start(attrs=layout_attrs(res.names, res.joint_rows, res.body_layout, res.body_kinds, res.dim),
                   meta=res.meta, columns={k: tuple(x.shape[1:]) for k, x in cols.items()})
        for lo in range(0, len(res), BLOCK):
            sink.append({k: x[lo:lo + BLOCK] if isinstance(x, Column) else np.asarray(x)[lo:lo + BLOCK]
                         for k, x in cols.items()})
        sink.close(res.meta, res.stats, status=res.meta.get("status", "ok"))
    except BaseException:
        sink.abort()
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(path)


def open_file(cls: type, path: str | Path):
    """A Result that reads its columns from an HDF5 results file when they are indexed (the
    file stays open until :meth:`close`); also a file a run is still writing (the rows on
    disk when opened: ``Result.open`` again sees more). Derived columns the file does not hold
    are computed from its rows through the scene it records."""
    store = FileStore(path)
    derive = None
    if any(k not in store.columns for k in DERIVED) and store.meta.get("scene_toml"):
        derive = Deriver(recipe=(store.meta["scene_toml"], store.meta.get("model_options") or {}))
    return cls(t=None, q=None, v=None, a=None, multipliers=None, work=None, dissipated=None,
               names=store.attrs["names"], joint_rows=store.attrs["joint_rows"], stats=store.stats,
               meta=store.meta, body_layout=store.attrs.get("body_layout"),
               body_kinds=store.attrs.get("body_kinds"), dim=store.attrs.get("dim"), derive=derive, store=store)


def load_file(cls: type, path: str | Path):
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


def read_csv(cls: type, path: str | Path):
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
        nq, nv = BODY_SIZES["rigid" if rigid else "particle", dim]
        blocks = {"q": nan(nq), "v": nan(nv), "a": nan(nv)}
        for suffix, (which, k) in _BODY_COLUMNS.items():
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
        # the joint type of the file's dimension whose coordinate labels the file has (none, or
        # several alike: "unknown")
        found = [kw for kw, labels in COORDINATE_LABELS.items()
                 if kw in JOINT_FIELDS[dim] and labels and all(f"joint {j}.{label}" in col for label in labels)]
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
               meta=dict(format="csv", file=str(path), not_in_csv=list(CSV_MISSING)),
               penalty_energy=energy["penalty"], body_layout=layout, body_kinds=kinds)


def scene_meta(cs) -> dict:
    """What every Result's meta says about the compiled scene that ran (both solvers): name, hash,
    TOML, version, provenance, and for an imported model its joints' coordinates (Result.joint)."""
    from .provenance import provenance

    if "scene-meta" not in cs.memo:  # the scene's part, from the compiled scene alone: once per compiled scene
        from . import __version__

        cs.memo["scene-meta"] = dict(scene=cs.scene.name, scene_hash=cs.scene_hash, scene_toml=cs.scene_toml,
                                     version=__version__)
    meta = dict(cs.memo["scene-meta"], provenance=provenance())  # (each Result its own nested dicts)
    if cs.scene.joint_space is not None:
        meta["joint_coordinates"] = cs.scene.joint_space.coordinate_meta()
    return meta


def layout_attrs(names: dict, joint_rows, body_layout, body_kinds, dim: int) -> dict:
    """The HDF5 attributes that describe a results file's columns (names, layout, units)."""
    return {"names": json.dumps(names), "joint_rows": json.dumps([list(r) for r in joint_rows]),
            "body_layout": json.dumps([list(r) for r in body_layout]), "body_kinds": json.dumps(list(body_kinds)),
            "dim": int(dim), "units": json.dumps(UNITS)}
