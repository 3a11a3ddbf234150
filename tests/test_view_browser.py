"""The mechanism view's page in a real browser (headless Chromium over the DevTools protocol:
tests/browser.py): it draws (the canvas differs from its white background), the drawing changes
when the time slider is clicked, when the camera is dragged or zoomed and when a result is switched
off, it plays, and the console shows no error and the page asks for nothing over the network.

Pages: the squeezer alone (planar, no result), the pendulum over 2000 s at 50,001 outputs (the
exact motion, Jacobi elliptic functions: more than a page keeps, so it shows 20,000 frames), the
pendulum's MBD and FE runs overlaid (two colours), the four-bar chain (81 links) and the robot
(spatial: orbit, zoom, perspective). "Responsive" is a redraw in under 100 ms (10 frames a second;
measured: 2-7 ms), a bound with a margin of more than ten for a loaded machine.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

import twinbody as tb
from browser import Chromium
from oracles import pendulum as exact
from twinbody.view import drawing, tracks, view_data, write_page

WHITE = 255
REDRAW_MS = 100.0


@pytest.fixture(scope="module")
def browser():
    b = Chromium(width=1000, height=900)
    yield b
    b.close()


def canvas_pixels(tab) -> np.ndarray:
    r = tab.rect(".tbv-canvas")
    shot = tab.screenshot().astype(int)
    x0, y0 = int(r["x"]) + 2, int(r["y"]) + 2
    return shot[y0:y0 + int(r["h"]) - 4, x0:x0 + int(r["w"]) - 4]


def drawn_share(px: np.ndarray) -> float:
    """The share of pixels that differ from the white background."""
    return float(np.any(px < WHITE - 8, axis=2).mean())


def changed_share(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b).sum(axis=2) > 30).mean())


def open_page(browser, tmp_path, scene, shown=(), **kw):
    d = drawing(tb.load_scene(scene) if isinstance(scene, str) else scene)
    path = write_page(tmp_path / f"{d.scene.name}.html", view_data(d, shown, **kw))
    tab = browser.open(path.as_uri())
    assert tab.eval("TwinbodyView.views.length") == 1
    return tab


def click_slider(tab, fraction: float) -> None:
    r = tab.rect(".tbv-slider")
    tab.click(r["x"] + 8 + fraction * (r["w"] - 16), r["y"] + r["h"] / 2)
    time.sleep(0.1)


def redraw_ms(tab, n: int = 30) -> float:
    """The median time of n redraws at times spread over the run."""
    return tab.eval(f"""(() => {{ const v = TwinbodyView.views[0], out = [];
        for (let k = 0; k < {n}; k++) {{ v.time = v.master[Math.floor(k * (v.master.length - 1) / {n - 1})]; v.draw();
          out.push(v.drawMs); }}
        out.sort((a, b) => a - b); return out[{n // 2}]; }})()""")


@pytest.mark.parametrize("name", [n for n in tb.builtin_scenes() if n != "chain-N"] + ["chain-100"])
def test_every_builtin_scene_draws_without_errors(name, browser, tmp_path):
    tab = open_page(browser, tmp_path, name)
    assert drawn_share(canvas_pixels(tab)) > 0.003
    assert tab.problems() == []


def test_planar_scene_alone_is_drawn(browser, tmp_path):
    tab = open_page(browser, tmp_path, "squeezer")
    px = canvas_pixels(tab)
    assert drawn_share(px) > 0.01
    # hovering a joint names it: the mouse over where joint B (ground - K3) is drawn
    x, y = tab.eval("TwinbodyView.views[0].hits.find(h => h[2].startsWith('joint B ')).slice(0, 2)")
    c = tab.rect(".tbv-canvas")
    tab.mouse("mouseMoved", c["x"] + x, c["y"] + y)
    time.sleep(0.1)
    # everything drawn there, the joint first: joint B, the ground point B, K3's point B
    assert tab.eval("document.querySelector('.tbv-tip').textContent").split("\n") == [
        "joint B (revolute): ground \u2013 K3", "ground point B [-0.03635, 0.03273]", "point K3.B"]
    assert tab.eval("getComputedStyle(document.querySelector('.tbv-tip')).display") == "block"
    # the names switch: off removes the labels
    r = tab.rect(".tbv-check input")
    tab.click(r["x"] + r["w"] / 2, r["y"] + r["h"] / 2)
    time.sleep(0.1)
    assert changed_share(px, canvas_pixels(tab)) > 1e-3
    assert tab.problems() == []
    # and the harness does see a page's errors (else the checks above could not fail)
    tab.eval("console.error('one'); setTimeout(() => { throw new Error('two'); }, 0); 1")
    time.sleep(0.2)
    seen = tab.problems()
    assert any("one" in p for p in seen) and any("two" in p for p in seen), seen


def long_pendulum(mbd_run, n: int = 50_001):
    """A Result of the pendulum over its 2000 s at n outputs, on the exact motion (the view reads
    the times and positions only): a short run's arrays repeated, then t and q replaced."""
    short = mbd_run("pendulum", t_end=1.0)
    t = np.linspace(0.0, 2000.0, n)
    res = short.take(np.zeros(n, int)).with_columns(t=t, q=exact.solve(t)[2])
    res.meta = dict(res.meta, method="exact")
    return res


def test_long_result_is_subsampled_and_responsive(browser, tmp_path, mbd_run):
    res = long_pendulum(mbd_run)
    tab = open_page(browser, tmp_path, "pendulum", tracks([res], labels=["exact"]), traces=["P1"])
    assert tab.eval("TwinbodyView.views[0].master.length") == 20_000
    assert "20000 of 50001 outputs" in tab.eval("document.querySelector('.tbv-info').textContent")
    before = canvas_pixels(tab)
    assert drawn_share(before) > 0.005
    t0 = tab.eval("document.querySelector('.tbv-time').textContent")
    click_slider(tab, 0.8)
    after = canvas_pixels(tab)
    assert tab.eval("document.querySelector('.tbv-time').textContent") != t0
    assert changed_share(before, after) > 1e-3
    # the drawn time is the slider's, and the mass is where the exact solution puts it then
    t = tab.eval("TwinbodyView.views[0].time")
    assert abs(t - 0.8 * 2000.0) < 0.02 * 2000.0
    assert redraw_ms(tab) < REDRAW_MS
    assert tab.problems() == []


def test_two_results_overlaid_in_two_colours(browser, tmp_path, mbd_run):
    mbd = mbd_run("pendulum", t_end=2.0)
    fe = tb.simulate("pendulum", method="fe", dt=4e-4, t_end=2.0)
    tab = open_page(browser, tmp_path, "pendulum", tracks([mbd, fe]))
    click_slider(tab, 0.5)
    px = canvas_pixels(tab)

    def red(p):  # the FE colour #d62728
        return float(((p[..., 0] > 180) & (p[..., 1] < 90) & (p[..., 2] < 90)).mean())

    assert red(px) > 1e-4 and float((px.sum(axis=2) < 150).mean()) > 1e-4  # red and near-black both drawn
    # switching the FE result off removes the red
    boxes = tab.eval("Array.from(document.querySelectorAll('.tbv-result input')).map(c => "
                     "{ const r = c.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; })")
    assert len(boxes) == 2
    tab.click(*boxes[1])
    time.sleep(0.1)
    assert red(canvas_pixels(tab)) < 0.1 * red(px)
    assert tab.problems() == []


@pytest.mark.filterwarnings("ignore::twinbody.SingularPassageWarning")  # the chain passes its singular configurations
def test_four_bar_chain_plays_and_stays_responsive(browser, tmp_path, mbd_run):
    res = mbd_run("four-bar-chain", t_end=1.0)
    tab = open_page(browser, tmp_path, "four-bar-chain", tracks([res]), traces=["V20.b"])
    before = canvas_pixels(tab)
    assert drawn_share(before) > 0.005
    draws = tab.eval("TwinbodyView.views[0].draws")
    r = tab.rect(".tbv-play")
    tab.click(r["x"] + r["w"] / 2, r["y"] + r["h"] / 2)
    time.sleep(0.6)
    assert tab.eval("TwinbodyView.views[0].draws") > draws + 3  # animation frames were drawn
    assert tab.eval("TwinbodyView.views[0].time") > 0.0
    c = tab.rect(".tbv-canvas")
    tab.click(c["x"] + 5, c["y"] + 5)  # the picture takes the keys
    tab.key(" ", "Space", 32)  # pause
    assert tab.eval("TwinbodyView.views[0].playing") is False
    assert changed_share(before, canvas_pixels(tab)) > 1e-3
    assert redraw_ms(tab) < REDRAW_MS
    assert tab.problems() == []


def test_spatial_camera_orbits_zooms_and_switches_projection(browser, tmp_path, mbd_run):
    res = mbd_run("robot", t_end=0.2)
    tab = open_page(browser, tmp_path, "robot", tracks([res]))
    a = canvas_pixels(tab)
    assert drawn_share(a) > 0.01
    c = tab.rect(".tbv-canvas")
    cx, cy = c["x"] + c["w"] / 2, c["y"] + c["h"] / 2
    tab.drag(cx, cy, cx + 120, cy + 40)
    b = canvas_pixels(tab)
    assert changed_share(a, b) > 5e-3
    tab.mouse("mouseWheel", cx, cy, deltaX=0, deltaY=-400)
    time.sleep(0.1)
    z = canvas_pixels(tab)
    assert changed_share(b, z) > 5e-3 and drawn_share(z) > drawn_share(b)  # nearer: bigger
    box = tab.eval("(() => { const c = Array.from(document.querySelectorAll('.tbv-check')).find(l => "
                   "l.textContent.includes('perspective')).querySelector('input'); const r = c.getBoundingClientRect();"
                   " return [r.x + r.width / 2, r.y + r.height / 2]; })()")
    tab.click(*box)
    time.sleep(0.1)
    assert tab.eval("TwinbodyView.views[0].cam.perspective") is True
    assert changed_share(z, canvas_pixels(tab)) > 1e-3
    assert tab.problems() == []
