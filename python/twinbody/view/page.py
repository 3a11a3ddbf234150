"""The self-contained HTML page of a mechanism view: the data of a :class:`~.geometry.Drawing` and
its results as JSON (poses as base64 float32), and the viewer (viewer.js, viewer.css, page.html:
package data written for twinbody) inlined, so that the page opens offline and alone.

Size. A page keeps at most ``MAX_FRAMES`` frames of each result and ``MAX_NUMBERS`` pose numbers
in all (4 bytes each, about 5.3 MB of base64 at the limit); a result with more outputs is shown at
that many frames, evenly spread in time (:func:`~.geometry.subsample`), and the page says so.
"""
from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import SceneError
from .geometry import Drawing, subsample

MAX_FRAMES = 20_000        # frames kept per result
MAX_NUMBERS = 1_000_000    # pose numbers kept in one page (all results)
PALETTE = {"mbd": "#000000", "fe": "#d62728", "fe2": "#1f77b4", "fe-smooth": "#2ca02c", "fe-eq": "#9467bd"}
MORE = ("#ff7f0e", "#8c564b", "#e377c2", "#17becf")
SCENE_COLOR = "#1f5fa8"    # the scene drawn alone (no result)
NAMES_UP_TO = 40           # names drawn by default when the scene has at most this many named elements


def named_elements(drawing: Drawing) -> int:
    """Bodies, joints, springs and ground points: what would be labelled."""
    return len(drawing.bodies) + len(drawing.joints) + len(drawing.springs) + len(drawing.ground)


@dataclass
class Track:
    """One result as a view shows it."""
    label: str
    result: object             # twinbody.Result
    color: str
    visible: bool = True


def tracks(results: Sequence, labels: Sequence[str] | None = None, roles: Sequence[str] | None = None) -> list[Track]:
    """Tracks for results with the report's colours: MBD black, the first FE red, then blue, green,
    purple (by ``roles``, default the results' methods). Labels default to the method."""
    out, used = [], set()
    for i, r in enumerate(results):
        method = str(r.meta.get("method") or r.meta.get("format") or "result")
        role = roles[i] if roles else (method if method not in used else f"{method}{sum(1 for u in used if u.startswith(method)) + 1}")
        used.add(role)
        color = PALETTE.get(role) or MORE[i % len(MORE)]
        label = labels[i] if labels and i < len(labels) and labels[i] else method.upper()
        out.append(Track(label, r, color))
    return out


def frame_budget(drawing: Drawing, n_tracks: int, max_frames: int = MAX_FRAMES, max_numbers: int = MAX_NUMBERS) -> int:
    """Frames kept of each result: ``max_frames``, fewer when the page would hold more than
    ``max_numbers`` pose numbers (at least 2: the first and the last)."""
    per = max_numbers // max(1, drawing.npose * max(1, n_tracks))
    return max(2, min(int(max_frames), int(per)))


def camera(drawing: Drawing) -> dict:
    """The default camera: up against gravity (planar: y; spatial without gravity: z), looking
    from azimuth 35 degrees off the horizontal axis e1 and 25 degrees above the horizon."""
    if drawing.dim == 2:
        return {"up": [0.0, 1.0, 0.0], "e1": [1.0, 0.0, 0.0], "azimuth": 0.0, "elevation": 0.0}
    g = np.asarray(drawing.scene.gravity, float)
    up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    axes = np.eye(3)
    e1 = axes[int(np.argmin(np.abs(axes @ up)))]
    e1 = e1 - (e1 @ up) * up
    e1 /= np.linalg.norm(e1)
    return {"up": up.tolist(), "e1": e1.tolist(), "azimuth": math.radians(35.0), "elevation": math.radians(25.0)}


def padded_bounds(drawing: Drawing, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box around every vertex and ground point over the poses, 6 % of its diagonal wider on
    each side (a scene of no extent: its largest body's size, or 1 m)."""
    lo, hi = drawing.bounds(poses)
    size = float(np.linalg.norm(hi - lo))
    if not size > 0:
        size = max([float(np.ptp(b.verts, axis=0).max()) for b in drawing.bodies] + [1.0])
    return lo - 0.06 * size, hi + 0.06 * size


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def resolve_traces(drawing: Drawing, names: Sequence[str]) -> list[tuple[int, int]]:
    """``BODY`` (its centre of mass) or ``BODY.POINT`` -> (body index, vertex index)."""
    out = []
    by_name = {b.name: i for i, b in enumerate(drawing.bodies)}
    for text in names:
        body, _, point = text.partition(".")
        if body not in by_name and text in by_name:
            body, point = text, ""
        if body not in by_name:
            raise SceneError(f"--trace {text!r}: no body {body!r}; bodies: {list(by_name)[:20]}")
        b = drawing.bodies[by_name[body]]
        if not point or point == "centre" and all(n != "centre" for n, _ in b.points):
            out.append((by_name[body], b.centre))
            continue
        vi = next((v for n, v in b.points if n == point), None)
        if vi is None:
            raise SceneError(f"--trace {text!r}: body {body!r} has no point {point!r}; points: "
                             f"{[n for n, _ in b.points]} (or give the body alone for its centre of mass)")
        out.append((by_name[body], vi))
    return out


def view_data(drawing: Drawing, shown: Sequence[Track] = (), *, traces: Sequence[str] = (), labels: bool | None = None,
              max_frames: int = MAX_FRAMES, max_numbers: int = MAX_NUMBERS) -> dict:
    """The page's data: the drawing, the default camera and, per track, the kept frames' times and
    poses (base64 float64 / float32) with a note of how many outputs they are of."""
    d, dim = drawing, drawing.dim
    keep = frame_budget(d, len(shown), max_frames, max_numbers)
    initial = d.initial_pose()
    results, spans = [], [initial[None]]
    for tr in shown:
        res = tr.result
        t = np.asarray(res.t, float)
        idx = subsample(t, keep)
        poses = d.result_poses(res, tr.label)[idx]
        spans.append(poses[np.all(np.isfinite(poses), axis=1)])
        n = len(t)
        note = (f"all {n} outputs, t = {t[0]:g}..{t[-1]:g} s" if len(idx) == n else
                f"{len(idx)} of {n} outputs, evenly spread over t = {t[0]:g}..{t[-1]:g} s (a page keeps at most "
                f"{max_frames} frames per result and {max_numbers:,} pose numbers in all)")
        forces = d.force_values(t[idx]) if any(x["kind"] == "force" for x in d.drives) else None
        results.append({"label": tr.label, "color": tr.color, "visible": bool(tr.visible), "note": note,
                        "t": _b64(t[idx], "<f8"), "poses": _b64(poses, "<f4"),
                        "forces": None if forces is None else _b64(forces, "<f4")})
    lo, hi = padded_bounds(d, np.concatenate(spans))
    bodies = [{"name": b.name, "kind": b.kind, "mass": b.mass,
               "outline": {"kind": b.outline.kind, "faces": b.outline.faces,
                           "edges": [list(map(int, e)) for e in b.outline.edges]},
               "verts": np.round(b.verts, 12).tolist(), "points": [[n, int(v)] for n, v in b.points],
               "centre": b.centre} for b in d.bodies]
    f0 = d.force_values(np.array([0.0])) if any(x["kind"] == "force" for x in d.drives) else None
    drives, fi = [], 0
    for x in d.drives:
        x = {k: v for k, v in x.items() if k != "laws"}
        if x["kind"] == "force":
            x["value0"] = f0[0, fi].tolist()
            fi += 1
        drives.append(x)
    s = d.scene
    return {"v": 1, "name": s.name, "description": s.description, "dim": dim, "gravity": [float(x) for x in s.gravity],
            "t_end": float(s.t_end), "bounds": [lo.tolist(), hi.tolist()], "camera": camera(d),
            "bodies": bodies, "ground": d.ground, "joints": d.joints, "springs": d.springs, "drives": drives,
            "layout": [list(x) for x in d.layout], "npose": d.npose, "initial": initial.tolist(),
            "results": results, "traces": [list(x) for x in resolve_traces(d, traces)],
            "labels": bool(named_elements(d) <= NAMES_UP_TO if labels is None else labels),
            "limits": {"max_frames": int(max_frames), "max_numbers": int(max_numbers), "frames_kept": keep}}


def _asset(name: str) -> str:
    return (resources.files("twinbody.view") / name).read_text(encoding="utf-8")


def fragment(data: dict, element_id: str = "tbv") -> str:
    """The view as an HTML fragment (style, a div, the data and the script) for any page."""
    js = _asset("viewer.js")
    if "</script" in js.lower():  # it could not be inlined
        raise RuntimeError("viewer.js contains '</script'")
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/").replace("<!--", "<\\!--")
    return (f"<style>{_asset('viewer.css')}</style>\n<div class='tbv' id='{element_id}'></div>\n"
            f"<script type='application/json' id='{element_id}-data'>{payload}</script>\n<script>{js}</script>\n"
            f"<script>TwinbodyView.mount(document.getElementById('{element_id}'), "
            f"JSON.parse(document.getElementById('{element_id}-data').textContent));</script>")


def html_page(data: dict, *, title: str | None = None, footer: str = "") -> str:
    """The standalone page: one file, no network needed to open it."""
    title = title or f"twinbody: {data['name']}"
    hint = ("drag: orbit, shift-drag: pan" if data["dim"] == 3 else "drag: pan") + \
        ", wheel: zoom, double-click: reset; hover for names" + ("; space: play/pause, arrows: step" if data["results"] else "")
    return (_asset("page.html").replace("{{title}}", html.escape(title))
            .replace("{{description}}", html.escape(data.get("description") or ""))
            .replace("{{hint}}", html.escape(hint)).replace("{{footer}}", html.escape(footer))
            .replace("{{view}}", fragment(data)))


def write_page(path: str | Path, data: dict, **kw) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(html_page(data, **kw), encoding="utf-8")
    tmp.replace(path)
    return path
