"""The report: figures (matplotlib, Agg), tables (CSV, Markdown, HTML) and one self-contained HTML page.

:mod:`twinbody.studies.compare` and :mod:`twinbody.studies.bench` build the content as plain data (:class:`Figure`,
:class:`Table`, :class:`Section`); this module only renders and writes it. A report folder holds

* ``index.html``: every figure embedded as a base64 PNG (no external file, style sheet or script:
  it opens offline and can be mailed alone), the tables, the machine and the package versions;
* ``figures/*.png``: the same figures as files;
* ``tables/*.csv`` (numbers at full precision, units in the column names) and ``tables/*.md``;
* ``results/*.h5``: the Results (:meth:`twinbody.Result.save`), and ``report.json`` (meta data);
* ``Report.attachments``: files a report adds (compare: ``view.html``, the mechanism view).

:func:`write_report` builds the folder next to its target and renames it into place only when it
is complete, so an interrupted or failed write never replaces a good report.
"""
from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TwinbodyError
from ..stream import _jsonable

# colours of the runs (the same run has the same colour in every figure)
COLORS = {"mbd": "black", "fe": "tab:red", "fe2": "tab:blue", "fe-smooth": "tab:green", "fe-eq": "tab:purple"}


# ------------------------------------------------------------------------------------ content
@dataclass
class Series:
    label: str | None
    x: np.ndarray
    y: np.ndarray
    color: str | None = None
    lw: float = 1.2
    ls: str = "-"
    alpha: float = 1.0
    marker: str | None = None
    z: int = 2
    notes: list = field(default_factory=list)   # (x, y, text) point labels


@dataclass
class Panel:
    ylabel: str
    series: list[Series]
    xlabel: str = "t [s]"
    title: str | None = None
    xlim: tuple[float, float] | None = None
    loglog: bool = False
    message: str | None = None   # shown in the panel instead of data (e.g. "FE run failed: ...")
    legend: bool = False         # a legend here too (the figure's first panel always has one)


@dataclass
class Figure:
    key: str                      # file stem, e.g. "fig06-reaction-B"
    title: str
    caption: str
    rows: list[list[Panel]]       # panels, row by row


@dataclass
class Table:
    key: str                      # file stem, e.g. "table2-crank-angle"
    title: str
    columns: list[str]
    rows: list[list[Any]]
    caption: str = ""
    digits: int = 5               # significant digits in Markdown/HTML (CSV: full precision)

    def column(self, name: str) -> list:
        i = self.columns.index(name)
        return [r[i] for r in self.rows]

    def to_csv(self, path: Path) -> None:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.columns)
            for r in self.rows:
                w.writerow([_csv_cell(x) for x in r])

    def _cells(self):
        return [[_fmt(x, self.digits) for x in r] for r in self.rows]

    def to_markdown(self) -> str:
        esc = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
        out = [f"### {self.title}", ""]
        if self.caption:
            out += [self.caption, ""]
        out.append("| " + " | ".join(esc(c) for c in self.columns) + " |")
        out.append("|" + "---|" * len(self.columns))
        out += ["| " + " | ".join(esc(c) for c in r) + " |" for r in self._cells()]
        return "\n".join(out) + "\n"

    def to_html(self) -> str:
        head = "".join(f"<th>{html.escape(str(c))}</th>" for c in self.columns)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in self._cells())
        cap = f"<p class='cap'>{html.escape(self.caption)}</p>" if self.caption else ""
        return (f"<h3 id='{self.key}'>{html.escape(self.title)}</h3>{cap}"
                f"<div class='tw'><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>")


@dataclass
class Section:
    title: str
    text: str = ""
    figures: list[Figure] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)


@dataclass
class Report:
    title: str
    sections: list[Section]
    results: dict = field(default_factory=dict)     # file stem -> Result
    meta: dict = field(default_factory=dict)        # machine, versions, options, timings
    notes: list[str] = field(default_factory=list)  # shown at the top (failures first)
    head_html: str = ""                             # HTML above the sections (compare: the mechanism, twinbody.view)
    attachments: dict = field(default_factory=dict)  # more files of the folder: relative path -> bytes


def _fmt(x: Any, digits: int) -> str:
    if x is None:
        return "—"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "—"
        if x == 0:
            return "0"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return f"{x:.{digits}g}"
    return str(x)


def _csv_cell(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    return str(x)


# ------------------------------------------------------------------------------------ figures
def render(fig: Figure, dpi: int = 110) -> bytes:
    """The figure as PNG bytes (matplotlib's Agg canvas: no display, no global pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure

    nrow = len(fig.rows)
    ncol = max(len(r) for r in fig.rows)
    mf = MplFigure(figsize=(5.2 * ncol if ncol > 1 else 9.0, 2.7 * nrow + 0.7), dpi=dpi)
    FigureCanvasAgg(mf)
    axes = mf.subplots(nrow, ncol, squeeze=False)
    for i, row in enumerate(fig.rows):
        for j in range(ncol):
            ax = axes[i][j]
            if j >= len(row):
                ax.set_visible(False)
                continue
            _draw_panel(ax, row[j], legend=(i == 0 and j == 0) or row[j].legend)
    mf.suptitle(fig.title, fontsize=11)
    mf.tight_layout()
    buf = io.BytesIO()
    mf.savefig(buf, format="png")
    return buf.getvalue()


def _draw_panel(ax, p: Panel, legend: bool = True) -> None:
    if p.message:
        ax.text(0.5, 0.5, p.message, ha="center", va="center", wrap=True, fontsize=8, transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_ylabel(p.ylabel, fontsize=8)
        return
    for s in p.series:
        x, y = np.asarray(s.x, float), np.asarray(s.y, float)
        if p.xlim is not None and not p.loglog and len(x) > 2:
            sel = (x >= p.xlim[0]) & (x <= p.xlim[1])
            x, y = x[sel], y[sel]
        ax.plot(x, y, label=s.label, color=s.color, lw=s.lw, ls=s.ls, alpha=s.alpha, marker=s.marker,
                ms=4, zorder=s.z)
        for nx, ny, text in s.notes:
            ax.annotate(text, (nx, ny), fontsize=6, xytext=(3, 3), textcoords="offset points", color=s.color)
    if p.loglog:
        ax.set_xscale("log")
        ax.set_yscale("log")
    if p.xlim is not None:
        ax.set_xlim(*p.xlim)
    ax.set_xlabel(p.xlabel, fontsize=8)
    ax.set_ylabel(p.ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, alpha=0.3, which="both" if p.loglog else "major")
    if p.title:
        ax.set_title(p.title, fontsize=9)
    if legend and any(s.label for s in p.series):
        ax.legend(fontsize=6.5, loc="best")


# ------------------------------------------------------------------------------------ writing
_CSS = """body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1200px;
margin:1.5em auto;padding:0 1em;color:#222}h1{font-size:1.5em}h2{border-bottom:1px solid #ccc;margin-top:2em}
h3{font-size:1.05em;margin-bottom:.3em}figure{margin:1em 0}img{max-width:100%;border:1px solid #eee}
figcaption,.cap{font-size:.9em;color:#444}table{border-collapse:collapse;font-size:.85em}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}.tw{overflow-x:auto}.note{background:#fff4e0;
border-left:4px solid #e69500;padding:.4em .8em}.fail{background:#ffe8e8;border-left-color:#d00}
code{background:#f4f4f4;padding:0 .2em}"""


def _html_page(report: Report, images: dict[str, bytes], files: list[str]) -> str:
    out = ["<!doctype html><html lang='en'><head><meta charset='utf-8'>",
           f"<title>{html.escape(report.title)}</title><style>{_CSS}</style></head><body>",
           f"<h1>{html.escape(report.title)}</h1>"]
    m = report.meta
    if m.get("command"):
        out.append(f"<p>Command: <code>{html.escape(m['command'])}</code>; written {html.escape(m.get('written', ''))}.</p>")
    for n in report.notes:
        cls = "note fail" if n.lower().startswith(("failed", "error")) else "note"
        out.append(f"<p class='{cls}'>{html.escape(n)}</p>")
    out.append(report.head_html)
    toc = "".join(f"<li><a href='#s{i}'>{html.escape(s.title)}</a></li>" for i, s in enumerate(report.sections))
    out.append(f"<ul>{toc}</ul>")
    for i, s in enumerate(report.sections):
        out.append(f"<h2 id='s{i}'>{html.escape(s.title)}</h2>")
        if s.text:
            out += [f"<p>{html.escape(par)}</p>" for par in s.text.split("\n\n")]
        for t in s.tables:
            out.append(t.to_html())
        for f in s.figures:
            b64 = base64.b64encode(images[f.key]).decode("ascii")
            out.append(f"<figure id='{f.key}'><img alt='{html.escape(f.title)}' src='data:image/png;base64,{b64}'>"
                       f"<figcaption><b>{html.escape(f.title)}.</b> {html.escape(f.caption)}</figcaption></figure>")
    out.append("<h2>Files in this folder</h2><ul>")
    out += [f"<li><a href='{html.escape(p)}'>{html.escape(p)}</a></li>" for p in files]
    out.append("</ul></body></html>")
    return "\n".join(out)


def write_report(report: Report, out: str | Path) -> Path:
    """Write the report folder ``out`` atomically: built in a temporary folder beside it, then
    renamed into place (the old report, if any, is removed only after that)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TwinbodyError(f"report target {out} exists and is not a folder; choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a report folder is an ordinary folder
    try:
        _write_into(report, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}-{time.time_ns()}"
        os.rename(out, old)
    try:
        os.rename(tmp, out)
    except BaseException:
        if old is not None:
            os.rename(old, out)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return out


def _write_into(report: Report, d: Path) -> None:
    (d / "figures").mkdir()
    (d / "tables").mkdir()
    files, images = [], {}
    for s in report.sections:
        for f in s.figures:
            if f.key in images:
                raise TwinbodyError(f"two figures named {f.key!r} in one report")
            png = render(f)
            images[f.key] = png
            (d / "figures" / f"{f.key}.png").write_bytes(png)
            files.append(f"figures/{f.key}.png")
        for t in s.tables:
            t.to_csv(d / "tables" / f"{t.key}.csv")
            (d / "tables" / f"{t.key}.md").write_text(t.to_markdown())
            files += [f"tables/{t.key}.csv", f"tables/{t.key}.md"]
    md = [f"# {report.title}", ""] + [f"> {n}\n" for n in report.notes]
    for s in report.sections:
        md += [f"## {s.title}", "", s.text, ""] + [t.to_markdown() for t in s.tables]
        md += [f"![{f.title}](figures/{f.key}.png)\n\n{f.caption}\n" for f in s.figures]
    (d / "report.md").write_text("\n".join(md))
    files.append("report.md")
    if report.results:
        (d / "results").mkdir()
        for stem, res in report.results.items():
            res.save(d / "results" / f"{stem}.h5")
            files.append(f"results/{stem}.h5")
    for rel, data in report.attachments.items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_bytes(data)
        files.append(rel)
    (d / "report.json").write_text(json.dumps(_jsonable(report.meta, nonfinite_to_none=True), indent=1))
    files.append("report.json")
    (d / "index.html").write_text(_html_page(report, images, files))


# ------------------------------------------------------------------------------------ machine
def machine_info() -> dict:
    """CPU model, cores, OS and the versions of the packages the numbers depend on."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mhz = None
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("cpu mhz"):
                    mhz = float(line.split(":", 1)[1])
                    break
    except (OSError, ValueError):
        pass
    info = {"cpu": cpu, "cpu MHz": mhz, "logical cores": os.cpu_count(),
            "cores usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "load average (1 min)": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
            "os": platform.platform(), "python": platform.python_version(),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")}
    for pkg in ("twinbody", "numpy", "scipy", "scikit-sundae", "h5py", "matplotlib"):
        try:
            info[pkg] = version(pkg)
        except PackageNotFoundError:
            info[pkg] = None
    return info


def machine_table(info: dict, extra: dict | None = None) -> Table:
    rows = [[k, "" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))] for k, v in info.items()]
    for k, v in (extra or {}).items():
        rows.append([k, f"{v:.4g}" if isinstance(v, float) else str(v)])
    return Table("machine", "Machine and package versions", ["item", "value"], rows,
                 caption="CPU times are process CPU time (all threads) of the solve alone; the load average "
                         "shows whether other work shared the machine while the runs went.")
