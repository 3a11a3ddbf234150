"""See the mechanism: a picture of a scene and an animation of its results.

* :func:`drawing` turns a Scene into what is drawn (:mod:`.geometry`);
* :func:`view_data` / :func:`write_page` make the self-contained HTML page (:mod:`.page`; the
  viewer is viewer.js, no library and no network);
* :func:`still_png` / :func:`animated_gif` draw the same for papers and slides (:mod:`.still`);
* :func:`report_view` is what ``twinbody compare`` puts at the top of its index.html.

``twinbody view SCENE [--result RUN.h5 ...] [--out DIR] [--png FILE] [--gif FILE]`` is the command
(docs/view.md).
"""
from __future__ import annotations

import base64
import html

from .geometry import Drawing, drawing, subsample  # noqa: F401
from .page import (MAX_FRAMES, MAX_NUMBERS, NAMES_UP_TO, Track, fragment, html_page, named_elements, tracks,  # noqa: F401
                   view_data, write_page)
from .still import animated_gif, still_png  # noqa: F401

VISIBLE_ROLES = ("mbd", "fe")  # the runs a report's view shows at first (the others can be switched on)


def report_view(scene, results: dict, labels: dict | None = None) -> tuple[str, dict]:
    """For a comparison report of ``scene`` with ``results`` (role -> Result): the HTML for the top
    of its index.html (the animated view with the runs overlaid, MBD and the first FE run shown,
    and a still of the scene at t0 with names) and the files to add to the folder (view.html,
    figures/scene-t0.png)."""
    d = drawing(scene)
    roles = list(results)
    shown = tracks([results[r] for r in roles], labels=[(labels or {}).get(r, r.upper()) for r in roles], roles=roles)
    for tr, role in zip(shown, roles):
        tr.visible = role in VISIBLE_ROLES
    data = view_data(d, shown)
    png = still_png(d, ())
    named = named_elements(d) <= NAMES_UP_TO
    b64 = base64.b64encode(png).decode("ascii")
    head = ("<h2 id='mechanism'>The mechanism</h2>"
            "<p>The runs overlaid (switch them on and off below the picture); drag, wheel and hover as in "
            "<a href='view.html'>view.html</a>, the same view as a page of its own. Each body is drawn from its "
            "attachment points (a dashed box: from its inertia, where its points do not span it).</p>"
            + fragment(data, "tbv-report")
            + f"<figure id='scene-t0'><img alt='the scene at t0' src='data:image/png;base64,{b64}'>"
            f"<figcaption><b>The scene {html.escape(scene.name)} at t0</b> (its initial pose as written)"
            + (", with the names of its bodies, joints, springs and ground points" if named else
               f" (names on hover in the view above: {named_elements(d)} are too many to print)")
            + ".</figcaption></figure>")
    files = {"view.html": html_page(data, title=f"twinbody: {scene.name}, the runs overlaid").encode("utf-8"),
             "figures/scene-t0.png": png}
    return head, files
