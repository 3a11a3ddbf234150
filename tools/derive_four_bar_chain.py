#!/usr/bin/env python3
"""Write the built-in N-four-bar scene file from its builder.

    python3 tools/derive_four_bar_chain.py           # (re)write python/twinbody/scenes/four-bar-chain.toml
    python3 tools/derive_four_bar_chain.py --check   # verify the committed file; exit 1 if it differs

The scene is twinbody.scenes.builders.four_bar_chain(40) (the N-four-bar mechanism, N = 40: 81
links of 1 m and 1 kg, see that function's docstring); the file is its TOML with a header. The
check also reloads the file and verifies that every joint closes (< 1e-12 m) and that the initial
velocities satisfy the joints (B0 = V0's top moves at 1 m/s along +x).
"""
from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
from twinbody.scenes.builders import four_bar_chain  # noqa: E402  (the installed package)
from generated import write_or_check  # noqa: E402  (tools/generated.py)

TARGET = REPO / "python" / "twinbody" / "scenes" / "four-bar-chain.toml"
HEADER = """\
# The N-four-bar mechanism, N = 40 (a benchmark for singular configurations): 81 uniform slender
# links of 1 m and 1 kg (inertia 1/12 kg m^2): vertical links V0..V40 pivoted on the ground at
# (k, 0) (joints O0..O40), their tops joined by horizontal links H0..H39 from (k, 1) to (k+1, 1)
# (joints L<k>: V_k's top - H_k's left end, R<k>: V_(k+1)'s top - H_k's right end). Gravity 9.81
# m/s^2 along -y. At t = 0 the vertical links stand vertical turning at -1 rad/s and the horizontal
# links translate at 1 m/s along +x: B0 = (0, 1), V0's top, moves at 1 m/s along +x. 20 s.
# Where the vertical links lie along the ground line the Jacobian loses N ranks (mobility 1 -> 41).
# Written by tools/derive_four_bar_chain.py from twinbody.scenes.builders.four_bar_chain(40);
# regenerate with that script, verify with --check.
"""


def text() -> str:
    return HEADER + four_bar_chain(40).to_toml()


def world(d, body, point):
    if body == "ground":
        return d["ground"]["points"][point]
    b = next(b for b in d["body"] if b["name"] == body)
    (x, y), a = b["position"], b["angle"]
    px, py = b["points"][point]
    return [x + math.cos(a) * px - math.sin(a) * py, y + math.sin(a) * px + math.cos(a) * py]


def velocity(d, body, point):
    if body == "ground":
        return [0.0, 0.0]
    b = next(b for b in d["body"] if b["name"] == body)
    a, w = b["angle"], b["angular_velocity"]
    px, py = b["points"][point]
    ox, oy = math.cos(a) * px - math.sin(a) * py, math.sin(a) * px + math.cos(a) * py
    return [b["velocity"][0] - w * oy, b["velocity"][1] + w * ox]


def check_closure(t: str) -> float:
    d = tomllib.loads(t)
    worst = 0.0
    for j in d["joint"]:
        p1, p2 = world(d, j["body1"], j["point1"]), world(d, j["body2"], j["point2"])
        v1, v2 = velocity(d, j["body1"], j["point1"]), velocity(d, j["body2"], j["point2"])
        worst = max(worst, math.dist(p1, p2), math.dist(v1, v2))
    b0 = velocity(d, "V0", "b")
    if abs(b0[0] - 1.0) > 1e-15 or abs(b0[1]) > 1e-15:
        raise SystemExit(f"B0 moves at {b0}, not (1, 0) m/s")
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="verify the committed file (exit 1 if it differs)")
    args = ap.parse_args(argv)
    t = text()
    worst = check_closure(t)
    if worst > 1e-12:
        print(f"a joint does not close: worst gap {worst:.3g}")
        return 1
    return write_or_check(TARGET, t, args.check, __file__, f"worst joint position/velocity gap {worst:.2g}")


if __name__ == "__main__":
    sys.exit(main())
