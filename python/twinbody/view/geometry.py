"""The mechanism as it is drawn: outlines, points, joints, springs and drives of a scene, in body
frames, and the poses of its bodies over time (the scene's initial pose or a Result's frames).

Built once from a :class:`~twinbody.scenes.scene.Scene`; the page (viewer.js) and the stills
(:mod:`twinbody.view.still`) both draw from it. Each body has one vertex array in its own frame
(``Body.verts``): its outline's vertices, then its attachment points; joints, springs and drives
refer to vertices by (body index, vertex index), or carry world coordinates on the ground (body
index -1). A pose is, per body, (x, y, angle) planar, (x, y, z, e0, e1, e2, e3) spatial, and the
position alone for a particle; ``Drawing.layout`` says where each body's pose sits in a pose vector.

Outlines. A body with two or more distinct attachment points is drawn from them: a rod between the
two farthest ones, or their convex hull (planar: a polygon; spatial: a solid, or a flat polygon when
they lie in a plane). A body whose points span less than a quarter of the box its inertia describes
(or that has none) is drawn as that box: the uniform box (planar: square plate) with its mass and
principal moments. A particle is a dot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError
from ..model import body_rotation
from ..scenes.elements import AXIS_JOINTS, BODY_SIZES, GROUND, inertia_matrix
from ..scenes.scene import Scene
from ..timelaw import compile_law

SPAN_SHARE = 0.25  # points spanning less than this share of the inertia box's diagonal: draw the box


@dataclass
class Outline:
    kind: str                      # "rod" | "poly" | "box" | "dot"
    nverts: int                    # its vertices are the body's first nverts vertices
    faces: list = field(default_factory=list)   # vertex index lists (poly and box)
    edges: list = field(default_factory=list)   # vertex index pairs drawn as lines (feature edges)


@dataclass
class DrawBody:
    name: str
    kind: str                      # "rigid" | "particle"
    mass: float
    outline: Outline
    verts: np.ndarray              # (k, dim) body frame: outline vertices, then points, then the centre
    points: list                   # (name, vertex index) of the attachment points

    @property
    def centre(self) -> int:
        """The vertex index of the centre of mass (the last vertex)."""
        return len(self.verts) - 1


@dataclass
class Drawing:
    scene: Scene
    dim: int
    bodies: list[DrawBody]
    ground: list                   # (name, world position)
    joints: list[dict]
    springs: list[dict]
    drives: list[dict]
    layout: list                   # (offset, size) of each body's pose in a pose vector
    npose: int

    # ---- poses ----------------------------------------------------------------------------------
    def initial_pose(self) -> np.ndarray:
        """(npose,) the scene's initial pose (as written: before assembly)."""
        out = np.zeros(self.npose)
        for b, (o, n) in zip(self.scene.bodies, self.layout):
            if b.is_particle:
                out[o:o + n] = b.position
            elif self.dim == 2:
                out[o:o + 3] = [*b.position, b.angle]
            else:
                q = np.asarray(b.orientation, float)
                out[o:o + 7] = [*b.position, *(q / np.linalg.norm(q))]
        return out

    def result_poses(self, res, label: str = "result") -> np.ndarray:
        """(n, npose) the poses of a Result's frames; a SceneError when the result is not of this
        scene (another dimension, or bodies it lacks)."""
        names = res.names.get("bodies", [])
        dim = getattr(res, "dim", None)
        missing = [b.name for b in self.bodies if b.name not in names]
        if dim != self.dim or missing:
            what = (f"it is {dim}-D, the scene {self.dim}-D" if dim != self.dim else
                    f"it has no bodies {missing[:10]}{' ...' if len(missing) > 10 else ''} (it has {names[:10]}"
                    f"{' ...' if len(names) > 10 else ''})")
            raise SceneError(f"{label} was not made from scene {self.scene.name!r}: {what}; give the scene the run "
                             "was made from (twinbody view SCENE --result RUN.h5)")
        out = np.zeros((len(res.t), self.npose))
        for b, (o, n) in zip(self.bodies, self.layout):
            v = res.body(b.name)
            if b.kind == "particle":
                out[:, o:o + n] = v.position
            elif self.dim == 2:
                out[:, o:o + 2], out[:, o + 2] = v.position, v.angle
            else:
                out[:, o:o + 3], out[:, o + 3:o + 7] = v.position, v.orientation
        return out

    def world(self, poses: np.ndarray) -> list[np.ndarray]:
        """Every body's vertices in the world: a list of (n, k, dim) arrays for poses (n, npose)."""
        poses = np.atleast_2d(poses)
        out = []
        for b, (o, n) in zip(self.bodies, self.layout):
            p = poses[:, o:o + self.dim]
            if b.kind == "particle":
                out.append(p[:, None, :] + 0.0 * b.verts[None])
            elif self.dim == 2:
                c, s = np.cos(poses[:, o + 2]), np.sin(poses[:, o + 2])
                x, y = b.verts[:, 0], b.verts[:, 1]
                out.append(np.stack([p[:, 0:1] + c[:, None] * x - s[:, None] * y,
                                     p[:, 1:2] + s[:, None] * x + c[:, None] * y], axis=-1))
            else:
                R = rotations(poses[:, o + 3:o + 7])
                out.append(p[:, None, :] + np.einsum("nij,kj->nki", R, b.verts))
        return out

    def bounds(self, poses: np.ndarray) -> np.ndarray:
        """(2, dim) the box holding every vertex and ground point over the poses."""
        pts = [w.reshape(-1, self.dim) for w in self.world(poses)] + [np.array([p for _, p in self.ground])
                                                                       .reshape(-1, self.dim)]
        allp = np.concatenate(pts)
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        if not len(allp):
            return np.zeros((2, self.dim))
        return np.stack([allp.min(axis=0), allp.max(axis=0)])

    def force_values(self, times: np.ndarray) -> np.ndarray:
        """(n, nforces, dim) the applied forces' world components at ``times`` (their laws)."""
        forces = [d for d in self.drives if d["kind"] == "force"]
        out = np.zeros((len(times), len(forces), self.dim))
        for i, d in enumerate(forces):
            for k, law in enumerate(d["laws"]):
                f = compile_law(law, state=True)
                # a law of the state has no value from the time alone: not drawn
                out[:, i, k] = np.nan if f.refs else [f.eval_py(float(t)) for t in times]
        return out


def rotations(e: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices (body to world) of unit quaternions (n, 4), e0 scalar."""
    e = np.asarray(e, float)
    e = e / np.linalg.norm(e, axis=1, keepdims=True)
    e0, e1, e2, e3 = e.T
    return np.stack([
        np.stack([1 - 2 * (e2 * e2 + e3 * e3), 2 * (e1 * e2 - e0 * e3), 2 * (e1 * e3 + e0 * e2)], -1),
        np.stack([2 * (e1 * e2 + e0 * e3), 1 - 2 * (e1 * e1 + e3 * e3), 2 * (e2 * e3 - e0 * e1)], -1),
        np.stack([2 * (e1 * e3 - e0 * e2), 2 * (e2 * e3 + e0 * e1), 1 - 2 * (e1 * e1 + e2 * e2)], -1)], 1)


# ---- outlines -------------------------------------------------------------------------------------

def inertia_box(b, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(sides, axes): the uniform box with the body's mass and principal moments (planar: the
    square plate with its moment), axes as columns in the body frame."""
    m = float(b.mass)
    if dim == 2:
        a = math.sqrt(max(6.0 * float(b.inertia) / m, 0.0))
        return np.array([a, a]), np.eye(2)
    J = np.array(inertia_matrix(b.inertia))
    ev, vec = np.linalg.eigh(J)
    # I_x = m (b^2 + c^2) / 12 and cyclic: a^2 = 6 (I_y + I_z - I_x) / m
    sq = np.array([ev[1] + ev[2] - ev[0], ev[0] + ev[2] - ev[1], ev[0] + ev[1] - ev[2]]) * 6.0 / m
    return np.sqrt(np.maximum(sq, 1e-6 * max(sq.max(), 1e-300))), vec


def _box(sides: np.ndarray, axes: np.ndarray, dim: int) -> tuple[np.ndarray, list, list]:
    h = 0.5 * sides
    if dim == 2:
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * h
        return corners @ axes.T, [[0, 1, 2, 3]], [(0, 1), (1, 2), (2, 3), (3, 0)]
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * h
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    edges = sorted({tuple(sorted((f[i], f[(i + 1) % 4]))) for f in faces for i in range(4)})
    return s @ axes.T, faces, edges


def _hull(pts: np.ndarray, dim: int):
    """(vertices, faces, edges) of the convex hull of pts, or None when they span no area (planar)
    or volume (spatial: then the hull of their plane is tried)."""
    from scipy.spatial import ConvexHull, QhullError

    scale = np.ptp(pts, axis=0).max()
    if dim == 2:
        try:
            h = ConvexHull(pts)
        except QhullError:
            return None
        if h.volume < 1e-9 * scale * scale:
            return None
        v = list(h.vertices)  # counter-clockwise
        return pts[v], [list(range(len(v)))], [(i, (i + 1) % len(v)) for i in range(len(v))]
    c = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - c)
    if sv[2] > 1e-6 * sv[0]:
        try:
            h = ConvexHull(pts)
        except QhullError:
            h = None
        if h is not None:
            keep = sorted(set(h.simplices.ravel()))
            ren = {k: i for i, k in enumerate(keep)}
            faces = [[ren[int(k)] for k in s] for s in h.simplices]
            normals = h.equations[:, :3]
            # feature edges: between facets of different planes (triangles of one face share a plane)
            owner: dict = {}
            for f, s in enumerate(h.simplices):
                for a, b in ((s[0], s[1]), (s[1], s[2]), (s[2], s[0])):
                    owner.setdefault(tuple(sorted((int(a), int(b)))), []).append(f)
            edges = [(ren[a], ren[b]) for (a, b), fs in owner.items()
                     if len(fs) != 2 or abs(float(normals[fs[0]] @ normals[fs[1]])) < 1 - 1e-9]
            return pts[keep], faces, edges
    if sv[1] <= 1e-6 * sv[0]:
        return None
    flat = _hull((pts - c) @ vt[:2].T, 2)
    if flat is None:
        return None
    v2, faces, edges = flat
    return c + v2 @ vt[:2], faces, edges


def outline(b, pts: np.ndarray, dim: int) -> tuple[Outline, np.ndarray]:
    """The outline of body ``b`` from its attachment points pts (k, dim): (Outline, its vertices)."""
    if b.is_particle:
        return Outline("dot", 1), np.zeros((1, dim))
    sides, axes = inertia_box(b, dim)
    uniq = np.unique(np.round(pts, 12), axis=0) if len(pts) else np.zeros((0, dim))
    span_pts = uniq if len(uniq) >= 2 else np.vstack([uniq, np.zeros((1, dim))])
    span = np.ptp(span_pts, axis=0).max() if len(span_pts) else 0.0
    if len(span_pts) < 2 or span < SPAN_SHARE * float(np.linalg.norm(sides)):
        v, faces, edges = _box(sides, axes, dim)
        return Outline("box", len(v), faces, edges), v
    hull = _hull(span_pts, dim) if len(span_pts) >= 3 else None
    if hull is not None:
        v, faces, edges = hull
        return Outline("poly", len(v), faces, edges), v
    d = np.linalg.norm(span_pts[:, None] - span_pts[None], axis=-1)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return Outline("rod", 2, [], [(0, 1)]), span_pts[[i, j]]


# ---- the drawing ----------------------------------------------------------------------------------

def _label(p) -> str:
    return p if isinstance(p, str) else "[" + ", ".join(f"{float(x):g}" for x in p) + "]"


def drawing(scene: Scene) -> Drawing:
    """The drawing of ``scene`` (validated first: a SceneError lists what is wrong)."""
    scene.validate()
    dim = scene.dimension
    # every body's attachment points: its named points, then the coordinates its elements use
    refs: dict[str, list] = {b.name: [(k, list(v)) for k, v in b.points.items()] for b in scene.bodies}

    def ref(body: str, point) -> None:
        if body == GROUND:
            return
        key = _label(point)
        if all(k != key for k, _ in refs[body]):
            refs[body].append((key, scene.point(body, point)))

    for j in scene.joints:
        ref(j.body1, j.point1), ref(j.body2, j.point2)
    for s in scene.springs:
        ref(s.body1, s.point1), ref(s.body2, s.point2)
    for f in scene.forces:
        ref(f.body, f.point)

    bodies, index, layout, off = [], {}, [], 0
    for i, b in enumerate(scene.bodies):
        pts = np.array([p for _, p in refs[b.name]], float).reshape(-1, dim)
        ol, ov = outline(b, pts, dim)
        verts = np.vstack([ov, pts.reshape(-1, dim), np.zeros((1, dim))])
        points = [(name, ol.nverts + k) for k, (name, _) in enumerate(refs[b.name])]
        bodies.append(DrawBody(b.name, b.kind, float(b.mass), ol, verts, points))
        index[b.name] = i
        n = BODY_SIZES[b.kind, dim][0]
        layout.append((off, n))
        off += n

    def at(body: str, point) -> dict:
        """Where an element attaches: a vertex of a body, or a world point on the ground."""
        if body == GROUND:
            return {"body": -1, "world": [float(x) for x in scene.point(GROUND, point)], "name": _label(point)}
        key = _label(point)
        db = bodies[index[body]]
        v = next(vi for name, vi in db.points if name == key)
        return {"body": index[body], "vertex": v, "name": key}

    joints = []
    for j in scene.joints:
        axis = None
        if dim == 3 and j.type in AXIS_JOINTS[3]:
            if j.axis1 is not None:
                axis = np.asarray(j.axis1, float)
            else:  # world frame at t = 0 -> body1's frame (as the model compiles it)
                axis = body_rotation(scene, j.body1).T @ np.asarray(j.axis, float)
            axis = (axis / np.linalg.norm(axis)).tolist()
        joints.append({"name": j.name, "type": j.type, "a": at(j.body1, j.point1), "b": at(j.body2, j.point2),
                       "body1": j.body1, "body2": j.body2, "axis": axis})
    springs = [{"name": s.name, "a": at(s.body1, s.point1), "b": at(s.body2, s.point2),
                "body1": s.body1, "body2": s.body2, "stiffness": float(s.stiffness), "damping": float(s.damping)}
               for s in scene.springs]
    jindex = {j["name"]: k for k, j in enumerate(joints)}
    drives = []
    for t in scene.torques:
        drives.append({"name": t.name, "kind": "torque", "body": index[t.body],
                       "reaction": index.get(t.reaction_body, -1) if t.reaction_body else -1,
                       "axis": [float(x) for x in (t.axis or [0.0, 0.0, 1.0])] if dim == 3 else None})
    for a in scene.actuators:
        drives.append({"name": a.name, "kind": "actuator", "joint": jindex[a.joint], "load": a.kind})
    for f in scene.forces:
        d = {"name": f.name, "kind": "force", "at": at(f.body, f.point), "laws": list(f.value)}
        drives.append(d)
    ground = [(k, [float(x) for x in v]) for k, v in scene.ground_points.items()]
    return Drawing(scene, dim, bodies, ground, joints, springs, drives, layout, off)


def subsample(t: np.ndarray, keep: int) -> np.ndarray:
    """Indices of at most ``keep`` outputs of times ``t``, evenly spread in time (the nearest output
    to each of ``keep`` even times), the first and the last always among them."""
    n = len(t)
    if n <= keep:
        return np.arange(n)
    want = np.linspace(t[0], t[-1], keep)
    k = np.clip(np.searchsorted(t, want), 1, n - 1)
    idx = np.where(np.abs(t[k - 1] - want) <= np.abs(t[k] - want), k - 1, k)
    return np.unique(np.concatenate([[0], idx, [n - 1]]))
