"""Pictures of a mechanism for papers and slides: a PNG still (:func:`still_png`) and an animated
GIF (:func:`animated_gif`), drawn by matplotlib (Agg) and written by Pillow, planar or spatial.

They draw what the page draws (outlines, points, ground points, joints, springs, drives, names, a
scale bar, the axes, gravity) from the same :class:`~.geometry.Drawing`; a spatial scene is seen
through the page's default camera (orthographic: the scale bar holds everywhere).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Sequence

import numpy as np

from ..analysis import nice_step
from .geometry import Drawing, rotations, subsample
from .page import NAMES_UP_TO, SCENE_COLOR, Track, camera, named_elements, padded_bounds

GIF_FRAMES = 60   # frames of an animated GIF (default)
GIF_SECONDS = 6.0  # its playing time (default)


class Projector:
    """World -> picture plane of the default camera: (x, y) and depth (larger: nearer)."""

    def __init__(self, drawing: Drawing):
        c = camera(drawing)
        self.dim = drawing.dim
        up, e1 = np.array(c["up"]), np.array(c["e1"])
        e2 = np.cross(up, e1)
        az, el = c["azimuth"], c["elevation"]
        d = np.cos(el) * (np.cos(az) * e1 + np.sin(az) * e2) + np.sin(el) * up
        r = np.cross(-d, up)
        r /= np.linalg.norm(r)
        self.basis = np.stack([r, np.cross(r, -d), d])  # rows: right, up, towards the eye

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        if self.dim == 2:
            return np.concatenate([p, np.zeros(p.shape[:-1] + (1,))], axis=-1)
        return p @ self.basis.T


def _pose_at(drawing: Drawing, track: Track, t: float) -> np.ndarray:
    """The track's pose at time t: linear between outputs (quaternions normalised)."""
    res = track.result
    poses = drawing.result_poses(res, track.label)
    ts = np.asarray(res.t, float)
    k = int(np.clip(np.searchsorted(ts, t), 1, max(len(ts) - 1, 1)))
    if len(ts) == 1:
        return poses[0]
    f = float(np.clip((t - ts[k - 1]) / (ts[k] - ts[k - 1]) if ts[k] > ts[k - 1] else 0.0, 0.0, 1.0))
    p = (1 - f) * poses[k - 1] + f * poses[k]
    if drawing.dim == 3:
        for b, (o, n) in zip(drawing.bodies, drawing.layout):
            if b.kind != "particle":
                q0, q1 = poses[k - 1, o + 3:o + 7], poses[k, o + 3:o + 7]
                q = (1 - f) * q0 + f * np.sign(q0 @ q1 or 1.0) * q1
                p[o + 3:o + 7] = q / np.linalg.norm(q)
    return p


def _draw(ax, drawing: Drawing, layers: list, proj: Projector, *, labels: bool, time: float | None) -> None:
    """One picture on ``ax``: layers are (pose, colour, label) drawn in order, the first with names."""
    from matplotlib.collections import LineCollection, PolyCollection

    dim = drawing.dim
    L = None
    for k, (pose, color, _) in enumerate(layers):
        W = [w[0] for w in drawing.world(pose[None])]  # per body (k, dim)
        S = [proj(w) for w in W]
        if L is None:
            allp = np.concatenate([s[:, :2] for s in S] + [proj(np.array([p for _, p in drawing.ground]).reshape(-1, dim))[:, :2]])
            L = float(np.linalg.norm(np.ptp(allp, axis=0))) or 1.0
        ink = "#333333" if k == 0 else color
        faces, fcol, rods, dots, coms = [], [], [], [], []
        for b, s in zip(drawing.bodies, S):
            ol = b.outline
            if ol.kind == "dot":
                dots.append(s[0, :2])
            elif ol.kind == "rod":
                rods.append(s[:2, :2])
            else:
                for f in ol.faces:
                    faces.append((float(np.mean(s[f, 2])), s[f, :2]))
                if ol.kind == "box" or dim == 3:
                    for a, e in ol.edges:
                        ax.plot(*s[[a, e], :2].T, color=color, lw=1.0, ls="--" if ol.kind == "box" else "-", zorder=2.2)
            if b.kind != "particle":
                coms.append(s[b.centre, :2])
        faces.sort(key=lambda x: x[0])
        if faces:
            alpha = 0.22 if dim == 2 else 0.16
            ax.add_collection(PolyCollection([f for _, f in faces], facecolors=color, alpha=alpha, zorder=2,
                                             edgecolors=color if dim == 2 else "none", linewidths=1.2))
        if rods:
            ax.add_collection(LineCollection(rods, colors="#222222", linewidths=5.5, capstyle="round", zorder=3))
            ax.add_collection(LineCollection(rods, colors=color, linewidths=3.8, capstyle="round", zorder=3.1))
            ax.add_collection(LineCollection(rods, colors="white", alpha=0.5, linewidths=3.8, capstyle="round", zorder=3.2))
        if dots:
            ax.scatter(*np.array(dots).T, s=60, c=color, edgecolors="#222222", zorder=3.3)
        if coms:
            ax.scatter(*np.array(coms).T, s=14, c="white", edgecolors=color, linewidths=0.9, zorder=3.4)
        pts = [s[v, :2] for b, s in zip(drawing.bodies, S) for _, v in b.points]
        if pts:
            ax.scatter(*np.array(pts).T, s=4, c="#222222", zorder=3.5)

        def where(a):
            return proj(np.array(a["world"]))[:2] if a["body"] < 0 else S[a["body"]][a["vertex"], :2]

        jx = []
        for j in drawing.joints:
            pa, pb = where(j["a"]), where(j["b"])
            if j["axis"] is not None:  # spatial axis joints: the axis, dashed (world: body1 turns it)
                b1 = j["a"]["body"]
                u = (np.asarray(j["axis"]) if b1 < 0 else
                     rotations(pose[None, drawing.layout[b1][0] + 3:drawing.layout[b1][0] + 7])[0] @ j["axis"])
                w0 = np.array(j["a"]["world"]) if b1 < 0 else W[b1][j["a"]["vertex"]]
                ends = proj(np.stack([w0 - 0.06 * L * u, w0 + 0.06 * L * u]))[:, :2]
                ax.plot(*ends.T, color=ink, lw=0.9, ls="--", zorder=3.65)
            if j["type"] == "distance":
                ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color=ink, lw=1.2, zorder=3.6)
                jx += [pa, pb]
            else:
                jx.append(pa)
            if labels and k == 0:
                ax.annotate(j["name"], pa, xytext=(4, -9), textcoords="offset points", fontsize=6.5, color="#333333")
        if jx:
            ax.scatter(*np.array(jx).T, s=26, c="white", edgecolors=ink, linewidths=1.1, zorder=3.7)
        for s in drawing.springs:
            pa, pb = where(s["a"]), where(s["b"])
            ax.plot(*_zigzag(pa, pb, 0.012 * L).T, color="#2a7d2a" if k == 0 else color, lw=1.0, zorder=3.55)
            if labels and k == 0:
                ax.annotate(s["name"], (pa + pb) / 2, xytext=(4, 4), textcoords="offset points", fontsize=6.5,
                            color="#2a7d2a")
        if labels and k == 0:
            for b, s in zip(drawing.bodies, S):
                ax.annotate(b.name, s[b.centre, :2], xytext=(5, 5), textcoords="offset points", fontsize=7.5,
                            color=color, weight="bold")
    g = proj(np.array([p for _, p in drawing.ground]).reshape(-1, dim))[:, :2]
    if len(g):
        ax.scatter(*g.T, marker="^", s=55, c="#dddddd", edgecolors="#555555", zorder=1.5)
        if labels:
            for (name, _), q in zip(drawing.ground, g):
                ax.annotate(name, q, xytext=(-6, -12), textcoords="offset points", fontsize=6.5, color="#555555",
                            ha="right")


def _zigzag(a: np.ndarray, b: np.ndarray, amp: float, n: int = 12) -> np.ndarray:
    d = b - a
    m = float(np.linalg.norm(d)) or 1.0
    nrm = np.array([-d[1], d[0]]) / m
    pts = [a]
    for i in range(1, n):
        f = 0.15 + 0.7 * (i - 0.5) / (n - 1)
        pts.append(a + f * d + (amp if i % 2 else -amp) * nrm)
    pts.append(b)
    return np.array(pts)


class _Canvas:
    """One matplotlib figure reused for every frame, with fixed limits (the camera stays put)."""

    def __init__(self, drawing: Drawing, shown: Sequence[Track], size, dpi, labels: bool):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.drawing, self.shown, self.labels = drawing, list(shown), labels
        self.proj = Projector(drawing)
        self.fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0.01, 0.01, 0.98, 0.98])
        spans = [drawing.initial_pose()[None]] + [drawing.result_poses(tr.result, tr.label)[subsample(tr.result.t, 2000)]
                                                   for tr in self.shown]
        lo, hi = padded_bounds(drawing, np.concatenate(spans))  # as the page: the scene and the whole motion
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in ((lo[2], hi[2]) if drawing.dim == 3 else (0.0,))])[:, :drawing.dim]
        c = self.proj(corners)[:, :2]
        self.lim = np.stack([c.min(axis=0), c.max(axis=0)])

    def render(self, time: float | None) -> None:
        from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

        ax, d = self.ax, self.drawing
        ax.clear()
        ax.set_axis_off()
        ax.set_aspect("equal")
        if self.shown:
            layers = [(_pose_at(d, tr, time), tr.color, tr.label) for tr in self.shown if tr.visible]
        else:
            layers = [(d.initial_pose(), SCENE_COLOR, None)]
        _draw(ax, d, layers, self.proj, labels=self.labels, time=time)
        (x0, y0), (x1, y1) = self.lim
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        w = self.ax.get_xlim()[1] - self.ax.get_xlim()[0]
        length = nice_step(w / 5)
        text = f"{length:g} m" if length >= 1 else (f"{100 * length:g} cm" if length >= 0.01 else f"{1000 * length:g} mm")
        ax.add_artist(AnchoredSizeBar(ax.transData, length, text, "lower left", frameon=False, size_vertical=0,
                                      fontproperties={"size": 8}))
        self._triad()
        head = [f"{d.scene.name}"] + ([f"t = {time:.6g} s"] if time is not None else [])
        ax.text(0.01, 0.99, "   ".join(head), transform=ax.transAxes, va="top", fontsize=9)
        for i, tr in enumerate(tr for tr in self.shown if tr.visible):
            ax.text(0.01, 0.94 - 0.05 * i, "\u25A0 " + tr.label, color=tr.color, transform=ax.transAxes, va="top",
                    fontsize=8)

    def _triad(self) -> None:
        ax, d = self.ax, self.drawing
        names = "xyz"[:d.dim]
        colors = ("#c0392b", "#27ae60", "#2c66c9")
        o = np.array([0.93, 0.08])
        for k, name in enumerate(names):
            v = self.proj(np.eye(d.dim)[k])[:2] * 0.045
            if np.linalg.norm(v) > 1e-3:
                ax.annotate("", o + v, o, xycoords="axes fraction", arrowprops=dict(arrowstyle="->", color=colors[k]))
            ax.text(*(o + 1.25 * v), name, transform=ax.transAxes, color=colors[k], fontsize=8, ha="center", va="center")
        g = np.asarray(d.scene.gravity, float)
        if np.linalg.norm(g) > 0:
            v = self.proj(g / np.linalg.norm(g))[:2] * 0.05
            top = np.array([0.96, 0.9])
            ax.annotate("", top + v / 2, top - v / 2, xycoords="axes fraction", arrowprops=dict(arrowstyle="->", color="#666666"))
            ax.text(top[0] - 0.02, top[1], "g", transform=ax.transAxes, color="#666666", fontsize=8, ha="right")

    def rgba(self) -> np.ndarray:
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba()).copy()

    def png(self) -> bytes:
        buf = io.BytesIO()
        self.fig.savefig(buf, format="png")
        return buf.getvalue()


def still_png(drawing: Drawing, shown: Sequence[Track] = (), path: str | Path | None = None, *, time: float | None = None,
              labels: bool | None = None, size=(8.0, 5.0), dpi: int = 120) -> bytes:
    """The mechanism at ``time`` (default: the first output; the scene's initial pose without
    results) as PNG bytes, written to ``path`` when given. ``labels``: the names (default: when the
    scene has at most NAMES_UP_TO named elements)."""
    if shown and time is None:
        time = float(min(tr.result.t[0] for tr in shown))
    if labels is None:
        labels = named_elements(drawing) <= NAMES_UP_TO
    cv = _Canvas(drawing, shown, size, dpi, labels)
    cv.render(time if shown else None)
    png = cv.png()
    if path is not None:
        Path(path).write_bytes(png)
    return png


def animated_gif(drawing: Drawing, shown: Sequence[Track], path: str | Path, *, frames: int = GIF_FRAMES,
                 seconds: float = GIF_SECONDS, labels: bool = False, size=(6.4, 4.0), dpi: int = 100) -> Path:
    """The motion of the shown results as an animated GIF of ``frames`` pictures evenly spread
    over their time span, played in ``seconds`` (looping)."""
    from PIL import Image

    if not shown:
        raise ValueError("an animated GIF needs a result (--result RUN.h5)")
    t0 = min(float(tr.result.t[0]) for tr in shown)
    t1 = max(float(tr.result.t[-1]) for tr in shown)
    cv = _Canvas(drawing, shown, size, dpi, labels)
    images = []
    for t in np.linspace(t0, t1, max(2, int(frames))):
        cv.render(float(t))
        images.append(Image.fromarray(cv.rgba()[:, :, :3]).quantize(colors=128, method=Image.Quantize.MEDIANCUT))
    ms = max(20, int(round(1000 * seconds / len(images))))
    path = Path(path)
    images[0].save(path, save_all=True, append_images=images[1:], duration=ms, loop=0, optimize=False)
    return path
