"""The sweep table: a row per run, written as runs finish, so that an interrupted sweep keeps them.

File layout (HDF5, h5py is already a dependency)::

    /                 attrs: format, meta (JSON: sweep name, scene, version, metrics hash, the
                      sweep spec), columns (JSON: name, kind, unit of every column, in order)
    /columns/<name>   one dataset per column, a row per run, rows in the sweep's run order;
                      attrs: unit, kind (float: NaN = not available; int; bool; str; json: a JSON
                      text per row, for lists and tables)

Writes are atomic (a temporary file, then a rename), at most once per ``interval`` seconds and at
the end. Between them every finished row is appended to ``<table>.journal`` (one JSON line per row,
flushed), which is what survives a killed process; reading a table (and ``--resume``) merges the
journal, and a clean end folds it into the table and removes it.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SweepError

FORMAT = "twinbody-sweep-table/1"
TIMING_COLUMNS = ("cpu_time", "wall_time", "worker")  # differ between executors and machines by nature


@dataclass(frozen=True)
class Column:
    name: str
    kind: str        # float, int, bool, str, json
    unit: str = ""


def column_kind(values: list[Any]) -> str:
    """The narrowest kind that holds these values (None = missing)."""
    present = [v for v in values if v is not None]
    missing = len(present) < len(values)
    if present and all(isinstance(v, bool) for v in present) and not missing:
        return "bool"
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present) and not missing:
        return "int"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return "float"
    if all(isinstance(v, str) for v in present):
        return "str"
    return "json"


def _value(col: Column, v: Any) -> Any:
    """A cell as the file gives it back (NaN and "" where a value is missing)."""
    if col.kind == "float":
        return math.nan if v is None else float(v)
    if col.kind == "str":
        return "" if v is None else str(v)
    return v


def _array(col: Column, values: list[Any]) -> np.ndarray:
    if col.kind == "float":
        return np.array([math.nan if v is None else float(v) for v in values], float)
    if col.kind == "int":
        return np.array(values, np.int64)
    if col.kind == "bool":
        return np.array(values, bool)
    if col.kind == "str":
        return np.array(["" if v is None else str(v) for v in values], object)
    return np.array([json.dumps(v, sort_keys=True) for v in values], object)


class SweepTable:
    """The rows of a sweep (finished or not), in run order. ``table["options.dt"]`` is a column as
    an array; ``table.rows()`` the rows as dicts; ``table.units`` the unit of each column."""

    def __init__(self, columns: list[Column], rows: list[dict], meta: dict):
        self.columns = list(columns)
        self.meta = dict(meta)
        self._rows = sorted(rows, key=lambda r: r["index"])

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    @property
    def units(self) -> dict[str, str]:
        return {c.name: c.unit for c in self.columns}

    def __getitem__(self, name: str) -> np.ndarray:
        for c in self.columns:
            if c.name == name:
                a = _array(c, [r.get(name) for r in self._rows])
                return np.array([json.loads(x) for x in a], object) if c.kind == "json" else a
        raise KeyError(f"no column {name!r}; columns: {self.names}")

    def rows(self) -> list[dict]:
        return [dict(r) for r in self._rows]

    @property
    def failed(self) -> list[dict]:
        return [dict(r) for r in self._rows if r.get("status") != "ok"]

    def differences(self, other: "SweepTable", ignore=TIMING_COLUMNS) -> list[str]:
        """What differs between two tables, value for value (NaN equals NaN), apart from ``ignore``
        (the timing columns by default: CPU and wall time and the worker differ by nature)."""
        out = []
        if self.names != other.names:
            out.append(f"columns differ: {self.names} vs {other.names}")
        if len(self) != len(other):
            out.append(f"{len(self)} rows vs {len(other)}")
        if out:
            return out
        for c in self.columns:
            if c.name in ignore:
                continue
            a, b = self[c.name], other[c.name]
            same = np.array_equal(a, b, equal_nan=True) if c.kind == "float" else list(a) == list(b)
            if not same:
                rows = [i for i in range(len(a)) if not (a[i] == b[i] or (c.kind == "float" and a[i] != a[i]
                                                                          and b[i] != b[i]))]
                out.append(f"column {c.name!r} differs in rows {rows[:10]}: {a[rows[0]]!r} vs {b[rows[0]]!r}")
        return out

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({n: self[n] for n in self.names})

    def __repr__(self) -> str:
        ok = sum(r.get("status") == "ok" for r in self._rows)
        return (f"SweepTable({self.meta.get('name')!r}: {len(self)} rows, {ok} ok, {len(self) - ok} failed; "
                f"{len(self.columns)} columns)")


def journal_path(path: Path) -> Path:
    return Path(str(path) + ".journal")


def _read_h5(path: Path) -> tuple[list[Column], list[dict], dict]:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise SweepError(f"{path}: not a twinbody sweep table (format {f.attrs.get('format')!r})")
            cols = [Column(**c) for c in json.loads(f.attrs["columns"])]
            meta = json.loads(f.attrs["meta"])
            data = {}
            for c in cols:
                ds = f["columns"][c.name]
                data[c.name] = ds.asstr()[()] if c.kind in ("str", "json") else ds[()]
    except OSError as e:
        raise SweepError(f"{path}: cannot read the sweep table ({e})") from None
    n = len(data[cols[0].name]) if cols else 0
    rows = []
    for i in range(n):
        row = {}
        for c in cols:
            v = data[c.name][i]
            row[c.name] = json.loads(v) if c.kind == "json" else (str(v) if c.kind == "str" else v.item())
        rows.append(row)
    return cols, rows, meta


def _read_journal(path: Path, metrics_hash: str | None = None) -> list[dict]:
    """The journal's rows (those of ``metrics_hash`` when given: a journal line carries it)."""
    jp = journal_path(path)
    if not jp.exists():
        return []
    rows = []
    for line in jp.read_text().splitlines():
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:  # a line torn by a kill: that run is simply run again
            continue
        if metrics_hash is not None and entry.get("metrics_hash") != metrics_hash:
            raise SweepError(f"{jp}: its metrics differ from this sweep's; use --overwrite")
        rows.append(entry["row"])
    return rows


def read_table(path: str | Path) -> SweepTable:
    """A sweep table from its file, with the rows of an unfinished sweep's journal."""
    path = Path(path)
    jp = journal_path(path)
    if not path.exists():
        raise SweepError(f"{path}: no such sweep table" + (" (only a journal: the sweep was killed before "
                                                           "its first write; rerun it with --resume)"
                                                           if jp.exists() else ""))
    cols, rows, meta = _read_h5(path)
    byk = {r["run_key"]: r for r in rows}
    for r in _read_journal(path):
        byk[r["run_key"]] = r
    return SweepTable(cols, list(byk.values()), meta)


class TableWriter:
    """Collects rows as runs finish and keeps the file (when there is one) up to date."""

    def __init__(self, path: str | Path | None, columns: list[Column], meta: dict, *, resume: bool = False,
                 overwrite: bool = False, interval: float = 1.0):
        self.path = None if path is None else Path(path)
        self.columns = list(columns)
        self.meta = dict(meta)
        self.interval = float(interval)
        self.rows: dict[str, dict] = {}
        self.previous: dict[str, dict] = {}   # rows found in the file when resuming
        self._journal = None
        self._last_write = -math.inf
        self._dirty = False
        if self.path is None:
            return
        jp = journal_path(self.path)
        if self.path.exists() or jp.exists():
            if resume:
                self.previous = self._load_previous()
            elif overwrite:
                self.path.unlink(missing_ok=True)
                jp.unlink(missing_ok=True)
            else:
                raise SweepError(f"{self.path} exists: use --resume to finish it (skipping the runs it has) or "
                                 "--overwrite to start again")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._journal = open(jp, "a")
        if not self.previous:
            self.write(force=True)  # the columns are in the file from the start

    def _load_previous(self) -> dict[str, dict]:
        rows: dict[str, dict] = {}
        if self.path.exists():
            _, old, meta = _read_h5(self.path)
            if meta.get("metrics_hash") != self.meta.get("metrics_hash"):
                raise SweepError(f"{self.path}: its metrics differ from this sweep's, so its rows cannot be "
                                 "reused; write to another table or use --overwrite")
            rows.update({r["run_key"]: r for r in old})
        for r in _read_journal(self.path, self.meta.get("metrics_hash")):
            rows[r["run_key"]] = r
        return rows

    def _cells(self, row: dict) -> dict:
        return {c.name: _value(c, row.get(c.name)) for c in self.columns}

    def keep(self, row: dict) -> None:
        """A row carried over from the file being resumed (not journaled again)."""
        row = self._cells(row)
        self.rows[row["run_key"]] = row
        self._dirty = True

    def add(self, row: dict) -> None:
        row = self._cells(row)
        self.rows[row["run_key"]] = row
        self._dirty = True
        if self._journal is not None:
            self._journal.write(json.dumps({"metrics_hash": self.meta.get("metrics_hash"), "row": row}) + "\n")
            self._journal.flush()
            if time.monotonic() - self._last_write >= self.interval:
                self.write()

    def table(self) -> SweepTable:
        return SweepTable(self.columns, list(self.rows.values()), self.meta)

    def write(self, force: bool = False) -> None:
        """Write every row so far (in run order) to the table file, atomically."""
        if self.path is None or not (self._dirty or force):
            return
        import h5py

        rows = sorted(self.rows.values(), key=lambda r: r["index"])
        tmp = Path(str(self.path) + ".tmp")
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["format"] = FORMAT
            f.attrs["meta"] = json.dumps(self.meta)
            f.attrs["columns"] = json.dumps([asdict(c) for c in self.columns])
            g = f.create_group("columns", track_order=True)
            for c in self.columns:
                a = _array(c, [r.get(c.name) for r in rows])
                ds = g.create_dataset(c.name, data=a, dtype=h5py.string_dtype() if a.dtype == object else a.dtype)
                ds.attrs["unit"] = c.unit
                ds.attrs["kind"] = c.kind
        os.replace(tmp, self.path)
        # the table now holds every journaled row: start the journal afresh
        if self._journal is not None:
            self._journal.close()
            self._journal = open(journal_path(self.path), "w")
        self._last_write = time.monotonic()
        self._dirty = False

    def close(self) -> None:
        """Final write; the journal goes (its rows are in the table)."""
        if self.path is None:
            return
        self.write(force=True)
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        journal_path(self.path).unlink(missing_ok=True)
