"""The mechanism view's page at its largest built-in cases: size, load and redraw time in headless
Chromium (tests/browser.py), frames kept. Writes benchmarks/view_page.md.

    python benchmarks/view_page.py            # runs the scenes first (about a minute)

Cases: the four-bar chain (81 links, 20 s, 2001 outputs) MBD and FE overlaid; the pendulum (2000 s,
4001 outputs) MBD and FE overlaid; the pendulum at 100,001 outputs (the exact motion: more than a
page keeps). Load: navigation start to the load event (parsing the page, decoding the poses, the
first draw); redraw: the median over 50 times spread over the run (a trace included).
"""
from __future__ import annotations

import base64
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import twinbody as tb  # noqa: E402
from browser import Chromium  # noqa: E402
from oracles import pendulum as exact  # noqa: E402
from twinbody.view import drawing, tracks, view_data, write_page  # noqa: E402

REDRAW = """(() => { const v = TwinbodyView.views[0], out = [];
  for (let k = 0; k < 50; k++) { v.time = v.master[Math.floor(k * (v.master.length - 1) / 49)]; v.draw(); out.push(v.drawMs); }
  out.sort((a, b) => a - b); return out[25]; })()"""


def cases():
    fb = tb.load_scene("four-bar-chain")
    yield "four-bar-chain, MBD + FE (dt 1.1e-5 s)", fb, [tb.simulate(fb), tb.simulate(fb, method="fe", dt=1.1e-5)], ["V20.b"]
    pd = tb.load_scene("pendulum")
    runs = [tb.simulate(pd), tb.simulate(pd, method="fe", dt=4.3e-4)]
    yield "pendulum 2000 s, MBD + FE (dt 4.3e-4 s)", pd, runs, ["P1"]
    t = np.linspace(0.0, 2000.0, 100_001)
    big = runs[0].take(np.zeros(100_001, int)).with_columns(t=t, q=exact.solve(t)[2])
    yield "pendulum 2000 s, exact motion at 100,001 outputs", pd, [big], ["P1"]


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        b = Chromium(1000, 900)
        try:
            for label, scene, results, traces in cases():
                d = drawing(scene)
                t0 = time.perf_counter()
                data = view_data(d, tracks(results), traces=traces)
                path = write_page(Path(tmp) / f"{len(rows)}.html", data)
                write_s = time.perf_counter() - t0
                tab = b.open(path.as_uri())
                load = tab.eval("performance.timing.loadEventEnd - performance.timing.navigationStart")
                mount = tab.eval("TwinbodyView.views[0].loadMs")
                redraw = tab.eval(REDRAW)
                problems = tab.problems()
                kept = " + ".join(f"{len(base64.b64decode(r['t'])) // 8} of {len(res.t)}" for r, res in zip(data["results"], results))
                rows.append([label, f"{path.stat().st_size / 1e6:.2f}", kept, f"{write_s:.2f}", f"{load:.0f}",
                             f"{mount:.0f}", f"{redraw:.1f}", "none" if not problems else "; ".join(problems)])
        finally:
            b.close()
    head = ["case", "page [MB]", "frames kept of outputs", "writing [s]", "load [ms]", "mount [ms]",
            "redraw, median [ms]", "console problems"]
    md = ["# The mechanism view's page at its largest built-in cases", "",
          f"`python benchmarks/view_page.py`, headless Chromium, {time.strftime('%Y-%m-%d')}; load: navigation "
          "start to the load event; mount: decoding the data and the first draw; redraw: median of 50 times "
          "spread over the run.", "",
          "| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
    (ROOT / "benchmarks" / "view_page.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
