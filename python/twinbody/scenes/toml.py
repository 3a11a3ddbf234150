"""A scene's TOML text: the line of each key in a file (key_lines), the problem list that names
key paths and their lines (_Problems), and writing a scene dict back as TOML (_dump_toml)."""
from __future__ import annotations

import math
import re
from typing import Any

from ..errors import SceneError


class _Problems:
    """Collects validation problems; raises them together. With ``lines`` (key path -> line of a
    TOML file, :func:`key_lines`) each problem in the message also names its line."""

    def __init__(self, file: str | None, lines: dict[str, int] | None = None):
        self.file = file
        self.lines = lines or {}
        self.items: list[str] = []
        self.paths: list[str] = []

    def add(self, path: str, message: str) -> None:
        self.items.append(f"{path}: {message}")
        self.paths.append(path)

    def line(self, path: str) -> int | None:
        """The line of ``path`` or of its nearest enclosing key that the file has."""
        while path:
            if path in self.lines:
                return self.lines[path]
            cut = max(path.rfind("."), path.rfind("["))
            path = path[:cut] if cut > 0 else ""
        return None

    def raise_if_any(self) -> None:
        if self.items:
            head = f"{len(self.items)} problem(s) in scene" + (f" {self.file}" if self.file else "")
            shown, lines = [], []
            for path, item in zip(self.paths, self.items):
                ln = self.line(path)
                lines.append(ln)
                shown.append(item if ln is None else f"{path} (line {ln}){item[len(path):]}")
            err = SceneError(head + ":\n  - " + "\n  - ".join(shown), file=None)
            err.problems = list(self.items)
            err.paths = list(self.paths)
            err.lines = lines
            err.file = self.file
            raise err

_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-]+)\s*\]\]?")

_KEYLINE = re.compile(r'^\s*([A-Za-z0-9_\-]+|"[^"]*")\s*=')


def key_lines(text: str) -> dict[str, int]:
    """Key paths of a TOML text (``body[2].mass``, ``ground.points.A``) -> their line (1-based), by
    a light scan of the headers and ``key =`` lines (tomllib gives no positions)."""
    out: dict[str, int] = {}
    counts: dict[str, int] = {}
    table = ""
    depth = 0  # open brackets of a multi-line value
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0] if '"' not in raw else raw
        if depth > 0:
            depth += line.count("[") - line.count("]")
            continue
        m = _HEADER.match(line)
        if m:
            name = m.group(2)
            if m.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = f"{name}[{counts[name]}]"
            else:
                head, _, rest = name.partition(".")
                table = f"{head}[{counts[head]}].{rest}" if head in counts and rest else name
            out.setdefault(table, no)
            continue
        k = _KEYLINE.match(line)
        if k:
            key = k.group(1).strip('"')
            out.setdefault(f"{table}.{key}" if table else key, no)
            value = line[k.end():]
            depth = max(0, value.count("[") - value.count("]"))
    return out


def _toml_value(v: Any) -> str:
    if hasattr(v, "tolist"):  # numpy scalars and arrays as the Python values they hold
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return repr(int(v))
    if isinstance(v, float):
        v = float(v)
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_value(k)


def _dump_toml(d: dict) -> str:
    lines = []
    for section, body in d.items():
        if isinstance(body, dict):
            subtables = {k: v for k, v in body.items() if isinstance(v, dict)}
            lines.append(f"[{section}]")
            lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in body.items() if k not in subtables]
            for k, v in subtables.items():
                lines.append(f"[{section}.{k}]")
                lines += [f"{_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
            lines.append("")
        else:
            for item in body:
                lines.append(f"[[{section}]]")
                subtables = {k: v for k, v in item.items() if k == "points"}
                lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in item.items() if k not in subtables]
                for k, v in subtables.items():
                    lines.append(f"[{section}.{k}]")
                    lines += [f"{_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items()]
                lines.append("")
    return "\n".join(lines)
