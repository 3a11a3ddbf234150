"""Models from the ecosystem: URDF and MJCF files as twinbody Scenes (docs/models.md).

``tb.load_scene("arm.urdf")`` (or ``.xml`` for MJCF) calls :func:`load_model`; a TOML scene with a
``[model]`` table includes a model and adds drives, springs, joints and options to it by the
file's link and joint names (:func:`scene_from_toml`). The Scene is a regular one (both solution
paths run it unchanged); ``scene.joint_space`` (:class:`~twinbody.importers.tree.JointSpace`)
keeps the file's joints, sets the initial state in joint coordinates and maps link frames.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import SceneError
from ..scenes.scene import Scene
from ..scenes.toml import _Problems, key_lines
from ..scenes.validation import _check_keys
from .tree import JointSpace, build_scene  # noqa: F401

URDF_SUFFIXES = (".urdf",)
MJCF_SUFFIXES = (".xml", ".mjcf")
SUFFIXES = URDF_SUFFIXES + MJCF_SUFFIXES


def load_urdf(path: str | Path, *, positions: dict | None = None, rates: dict | None = None,
              merge_fixed: bool = True, base: str = "fixed") -> Scene:
    """A URDF file as a Scene: links as spatial bodies (merged across fixed joints unless
    ``merge_fixed=False``), joints by their URDF names, initial joint ``positions`` and ``rates``
    by joint name, ``base`` "fixed" (the root link welded to the world) or "free" (a floating
    base, joint "root_joint")."""
    from . import urdf

    path = _existing(path)
    return build_scene(urdf.read(path), merge_fixed=merge_fixed, base=base, positions=positions, rates=rates)


def load_mjcf(path: str | Path, *, positions: dict | None = None, rates: dict | None = None,
              merge_fixed: bool = True, controls: dict | None = None, actuators: str = "import") -> Scene:
    """An MJCF file compiled by MuJoCo (the optional extra ``twinbody[mjcf]``) as a Scene.
    ``controls``: actuator name -> time law of its control (the torque or force is gear times
    it; default 0); ``actuators="ignore"`` leaves the file's actuators out."""
    from . import mjcf

    path = _existing(path)
    tree = mjcf.read(path, actuators=actuators)
    scene = build_scene(tree, merge_fixed=merge_fixed, base="fixed", positions=positions, rates=rates)
    mjcf.apply_controls(scene, tree, controls or {})
    return scene


def load_model(path: str | Path, **options) -> Scene:
    """A URDF (``.urdf``) or MJCF (``.xml``, ``.mjcf``) file as a Scene, by its suffix."""
    suffix = Path(path).suffix.lower()
    if suffix in URDF_SUFFIXES:
        return load_urdf(path, **options)
    if suffix in MJCF_SUFFIXES:
        return load_mjcf(path, **options)
    raise SceneError(f"{path}: unknown model format {suffix!r}: use .urdf (URDF) or .xml / .mjcf (MJCF)")


def _existing(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"model file not found: {path}")
    return path


MODEL_KEYS = ("file", "base", "merge_fixed", "positions", "rates", "controls", "actuators")
REFERENCES = {"joint": (("body1", "point1"), ("body2", "point2")), "spring": (("body1", "point1"), ("body2", "point2")),
              "force": (("body", "point"),), "torque": (("body", None), ("reaction_body", None))}


def scene_from_toml(d: dict, *, file: str | None, text: str | None) -> Scene:
    """A TOML scene whose ``[model]`` table includes a URDF or MJCF file. Its other tables add to
    the model; a body, point or axis1 that names a link of the model is in that link's frame
    (translated here into the frame of the body the link belongs to, or the world for links
    merged into the ground)."""
    p = _Problems(file, key_lines(text) if text is not None else None)
    m = d["model"]
    if not isinstance(m, dict):
        p.add("model", "must be a table ([model] with file = \"arm.urdf\")")
        p.raise_if_any()
    _check_keys(p, "model", m, required=("file",), optional=MODEL_KEYS[1:])
    head = d.get("scene", {})
    if isinstance(head, dict) and head.get("dimension", 3) != 3:
        p.add("scene.dimension", f"{head['dimension']!r}: a scene with a [model] is spatial (3)")
    if not isinstance(m.get("file", ""), str):
        p.add("model.file", f"{m['file']!r}: must be a path (a string)")
    for k in ("positions", "rates", "controls"):
        if k in m and not isinstance(m[k], dict):
            p.add(f"model.{k}", f"{m[k]!r}: must be a table of name = value")
    for k in ("merge_fixed",):
        if k in m and not isinstance(m[k], bool):
            p.add(f"model.{k}", f"{m[k]!r}: must be true or false")
    p.raise_if_any()
    path = Path(m["file"])
    if not path.is_absolute() and file and not file.startswith("<"):
        path = Path(file).parent / path
    suffix = path.suffix.lower()
    opts = {k: m[k] for k in ("positions", "rates", "merge_fixed") if k in m}
    if suffix in URDF_SUFFIXES:
        for k in ("controls", "actuators"):
            if k in m:
                p.add(f"model.{k}", "MJCF only (a URDF has no actuators: add [[actuator]] tables)")
        if "base" in m:
            opts["base"] = m["base"]
    elif suffix in MJCF_SUFFIXES:
        opts.update({k: m[k] for k in ("controls", "actuators") if k in m})
        if "base" in m:
            p.add("model.base", "URDF only (an MJCF model says itself which bodies are free)")
    else:
        p.add("model.file", f"{m['file']!r}: unknown model format {suffix!r}; use .urdf or .xml (MJCF)")
    p.raise_if_any()
    model = load_model(path, **opts)
    js: JointSpace = model.joint_space
    imported = model.to_dict()
    out = {k: v for k, v in d.items() if k != "model"}
    out["scene"] = {**imported["scene"], **(head if isinstance(head, dict) else {}), "dimension": 3}
    for section in ("body", "joint", "spring", "torque", "force", "actuator"):
        mine = d.get(section, [])
        if not isinstance(mine, list) or not all(isinstance(x, dict) for x in mine):
            continue  # Scene.from_dict reports it
        mine = [_in_body_frames(section, dict(item), js) for item in mine]
        out[section] = mine + imported.get(section, [])
    scene = Scene.from_dict(out, file=file, text=text)
    scene.joint_space = js
    return scene


def _in_body_frames(section: str, item: dict, js: JointSpace) -> dict:
    """Link names and link-frame coordinates of one table -> body names and body-frame ones."""
    for body_key, point_key in REFERENCES.get(section, ()):
        link = item.get(body_key)
        if not isinstance(link, str) or link not in js.links:
            continue
        point = item.get(point_key) if point_key else None
        if isinstance(point, (list, tuple)) and len(point) == 3 and all(isinstance(x, (int, float)) for x in point):
            item[body_key], item[point_key] = js.link_point(link, point)
        else:
            item[body_key] = js.links[link][0]
        if section == "joint" and body_key == "body1" and _vector3(item.get("axis1")):
            item["axis1"] = js.link_vector(link, item["axis1"])[1]
    return item


def _vector3(v) -> bool:
    return isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)
