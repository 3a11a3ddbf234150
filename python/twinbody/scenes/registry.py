"""The built-in scenes and loading a scene by name or path: a built-in scene file, ``chain-N``
(builders.py), a scene file, a URDF or MJCF model (twinbody.importers), or a scene file that
imports one (a ``[model]`` table, docs/models.md); and variants of the built-in scenes
(:func:`stiff_squeezer`)."""
from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from .. import importers
from ..errors import SceneError
from . import builders
from .builders import SQUEEZER_SPRING_LENGTH
from .scene import Scene


def builtin_scenes() -> dict[str, str]:
    """Built-in scene names and their descriptions (``chain-N`` stands for every N >= 1)."""
    out = {}
    for f in sorted(resources.files("twinbody.scenes").iterdir(), key=lambda f: f.name):
        if f.name.endswith(".toml"):
            d = tomllib.loads(f.read_text())
            out[f.name[:-5]] = d.get("scene", {}).get("description", "")
    out["chain-N"] = "planar chain of N rods pinned at the origin, released horizontal (any N >= 1, e.g. chain-100)"
    return out


def load_scene(name_or_path: str | Path) -> Scene:
    """A built-in scene by name (``twinbody scenes`` lists them; ``chain-N`` for any N >= 1 is
    built by :func:`twinbody.scenes.builders.chain_scene`), a scene file by path, or a URDF
    (``.urdf``) or MJCF (``.xml``, ``.mjcf``) model (:func:`twinbody.importers.load_model`)."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    if Path(name_or_path).suffix.lower() in importers.SUFFIXES:
        return importers.load_model(name_or_path)
    m = builders.CHAIN_NAME.match(str(name_or_path))
    if m and not Path(name_or_path).exists():
        return builders.chain_scene(int(m.group(1)))
    text = None
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise SceneError(f"scene file not found: {path}")
        if path.is_dir():
            raise SceneError(f"{path} is a folder, not a scene file: give a .toml file (or a built-in scene name)")
        file = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as e:
            raise SceneError(f"not a text file in UTF-8 (byte {e.object[e.start:e.start + 1]!r} at offset {e.start}): a "
                             "scene file is TOML text; save it as UTF-8", file=file) from None
        except OSError as e:
            raise SceneError(f"cannot read the file: {e.strerror or e}", file=file) from None
    else:
        res = resources.files("twinbody.scenes") / f"{name_or_path}.toml"
        if not res.is_file():
            raise SceneError(f"unknown scene {str(name_or_path)!r}: not a file and not a built-in scene; "
                             f"built-in: {sorted(builtin_scenes())}")
        file = f"<built-in {name_or_path}>"
        text = res.read_text()
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"not valid TOML: {e}", file=file) from None
    if "model" in d:  # a URDF/MJCF model with additions (docs/models.md)
        return importers.scene_from_toml(d, file=file, text=text)
    return Scene.from_dict(d, file=file, text=text)


def stiff_squeezer(factor: float, *, keep_preload: bool = True) -> Scene:
    """The squeezer with its spring ``factor`` times stiffer. ``keep_preload``: the same force at
    t = 0 (free length moved towards the initial length by 1/factor), so only the stiffness
    changes, not the load; otherwise the same free length (preload x factor)."""
    s = load_scene("squeezer")
    sp, = s.springs
    if keep_preload:
        sp.free_length = SQUEEZER_SPRING_LENGTH + (sp.free_length - SQUEEZER_SPRING_LENGTH) / factor
    sp.stiffness *= factor
    return s
