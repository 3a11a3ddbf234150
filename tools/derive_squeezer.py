#!/usr/bin/env python3
"""Derive the built-in Andrews' squeezer scene files from the benchmark's minimal angles.

    python3 tools/derive_squeezer.py           # (re)write python/twinbody/scenes/squeezer*.toml
    python3 tools/derive_squeezer.py --check   # verify the committed files; exit 1 if they differ

Source: the benchmark description "Andrews' squeezer" (shared/benchmarks/andrews-squeezer.md;
Hairer & Wanner, Solving ODEs II, sec. VII.7; IVP test set problem "andrews"; IFToMM A03).
From the published 30-digit consistent minimal angles (beta, Theta, gamma, Phi, delta, Omega,
epsilon) the script computes every body's centre of mass and absolute angle with the benchmark's
formulas, evaluated in 50-digit decimal arithmetic (stdlib `decimal`, so the output is the same
on every platform) and rounded once to the nearest double. It then checks, in ordinary floats
and from the values exactly as written, that all 10 revolute joints close (the two attached
points' world positions coincide to < 1e-12 m) and prints the worst gap.

Standard library only.
"""
from __future__ import annotations

import argparse
import math
import sys
from decimal import Decimal as Dec, localcontext
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCENE_DIR = REPO / "python" / "twinbody" / "scenes"
CLOSURE_TOL = 1e-12  # m

# ----------------------------------------------------------------------------- benchmark data
P = {k: Dec(v) for k, v in {
    "m1": "0.04325", "m2": "0.00365", "m3": "0.02373", "m4": "0.00706", "m5": "0.07050",
    "m6": "0.00706", "m7": "0.05498",
    "I1": "2.194e-6", "I2": "4.410e-7", "I3": "5.255e-6", "I4": "5.667e-7", "I5": "1.169e-5",
    "I6": "5.667e-7", "I7": "1.912e-5",
    "rr": "0.007", "ra": "0.00092", "d": "0.028", "da": "0.0115", "e": "0.02", "ea": "0.01421",
    "zf": "0.02", "fa": "0.01421", "zt": "0.04", "ss": "0.035", "sa": "0.01874", "sb": "0.01043",
    "sc": "0.018", "sd": "0.02", "ta": "0.02308", "tb": "0.00916", "u": "0.04", "ua": "0.01228",
    "ub": "0.00449", "c0": "4530", "l0": "0.07785", "mom": "0.033",
}.items()}
GROUND = {"O": (Dec("0"), Dec("0")), "A": (Dec("-0.06934"), Dec("-0.00227")),
          "B": (Dec("-0.03635"), Dec("0.03273")), "C": (Dec("0.014"), Dec("0.072"))}

ANGLES = {  # consistent initial minimal angles, as published (all velocities zero)
    "beta": "-0.0617138900142764496358948458001",
    "Theta": "0",
    "gamma": "0.455279819163070380255912382449",
    "Phi": "0.222668390165885884674473185609",
    "delta": "0.487364979543842550225598953530",
    "Omega": "-0.222668390165885884674473185609",
    "epsilon": "1.23054744454982119249735015568",
}


def body_points(p):
    """Attachment points in the body frames (origin at the centre of mass), exact decimals."""
    z = Dec("0")
    return {
        "K1": {"O": (-p["ra"], z), "F": (p["rr"] - p["ra"], z)},
        "K2": {"E": (-(p["d"] - p["da"]), z), "F": (p["da"], z)},
        "K3": {"E": (-p["sb"], -(p["ss"] - p["sa"])), "D": (p["sd"] - p["sb"], p["sa"] - p["sc"]),
               "B": (-p["sb"], p["sa"])},
        "K4": {"E": (z, -p["ea"]), "G": (z, p["e"] - p["ea"])},
        "K5": {"A": (-p["ta"], -p["tb"]), "G": (p["zt"] - p["ta"], -p["tb"])},
        "K6": {"H": (-(p["zf"] - p["fa"]), z), "E": (p["fa"], z)},
        "K7": {"H": (p["ub"], -(p["u"] - p["ua"])), "A": (p["ub"], p["ua"])},
    }


JOINTS = [  # name, body1, point1, body2, point2 (body1's reaction on body2 is reported)
    ("O", "ground", "O", "K1", "O"),
    ("F", "K1", "F", "K2", "F"),
    ("E23", "K2", "E", "K3", "E"),
    ("E34", "K3", "E", "K4", "E"),
    ("E36", "K3", "E", "K6", "E"),
    ("G", "K4", "G", "K5", "G"),
    ("H", "K6", "H", "K7", "H"),
    ("A5", "ground", "A", "K5", "A"),
    ("A7", "ground", "A", "K7", "A"),
    ("B", "ground", "B", "K3", "B"),
]


# ----------------------------------------------------------------------------- decimal trig
def _dcos(x):
    with localcontext() as ctx:
        ctx.prec += 5
        i, last, s, fact, num, sign = 0, 0, Dec(1), 1, Dec(1), 1
        while s != last:
            last = s
            i += 2
            fact *= i * (i - 1)
            num *= x * x
            sign = -sign
            s += num / fact * sign
    return +s


def _dsin(x):
    with localcontext() as ctx:
        ctx.prec += 5
        i, last, s, fact, num, sign = 1, 0, x, 1, x, 1
        while s != last:
            last = s
            i += 2
            fact *= i * (i - 1)
            num *= x * x
            sign = -sign
            s += num / fact * sign
    return +s


# ----------------------------------------------------------------------------- derivation
def derive():
    """Centres of mass and absolute angles of K1..K7 (as floats) from the minimal angles."""
    with localcontext() as ctx:
        ctx.prec = 50
        p = P
        b, T, g, Ph, de, Om, ep = (Dec(ANGLES[k]) for k in
                                   ("beta", "Theta", "gamma", "Phi", "delta", "Omega", "epsilon"))
        xa, ya = GROUND["A"]
        xb, yb = GROUND["B"]
        c, s = _dcos, _dsin
        ef, zff = p["e"] - p["ea"], p["zf"] - p["fa"]
        com = {
            "K1": (p["ra"] * c(b), p["ra"] * s(b)),
            "K2": (p["rr"] * c(b) - p["da"] * c(b + T), p["rr"] * s(b) - p["da"] * s(b + T)),
            "K3": (xb + p["sa"] * s(g) + p["sb"] * c(g), yb - p["sa"] * c(g) + p["sb"] * s(g)),
            "K4": (xa + p["zt"] * c(de) + ef * s(Ph + de), ya + p["zt"] * s(de) - ef * c(Ph + de)),
            "K5": (xa + p["ta"] * c(de) - p["tb"] * s(de), ya + p["ta"] * s(de) + p["tb"] * c(de)),
            "K6": (xa + p["u"] * s(ep) + zff * c(Om + ep), ya - p["u"] * c(ep) + zff * s(Om + ep)),
            "K7": (xa + p["ua"] * s(ep) - p["ub"] * c(ep), ya - p["ua"] * c(ep) - p["ub"] * s(ep)),
        }
        phi = {"K1": b, "K2": b + T, "K3": g, "K4": Ph + de, "K5": de, "K6": Om + ep, "K7": ep}
        return ({k: (float(v[0]), float(v[1])) for k, v in com.items()},
                {k: float(v) for k, v in phi.items()})


def world(pos, angle, local):
    ca, sa = math.cos(angle), math.sin(angle)
    return (pos[0] + ca * local[0] - sa * local[1], pos[1] + sa * local[0] + ca * local[1])


def joint_gaps(bodies, ground, joints):
    """bodies: name -> (position, angle, {point: (x, y)}); returns [(joint name, gap in m)]."""
    def wp(body, point):
        if body == "ground":
            return ground[point]
        pos, ang, pts = bodies[body]
        return world(pos, ang, pts[point])
    out = []
    for name, b1, p1, b2, p2 in joints:
        w1, w2 = wp(b1, p1), wp(b2, p2)
        out.append((name, math.hypot(w1[0] - w2[0], w1[1] - w2[1])))
    return out


# ----------------------------------------------------------------------------- TOML output
def f2s(x: float) -> str:
    x = float(x)
    if x == 0.0:
        x = 0.0  # no "-0.0"
    return repr(x)


def vec(v) -> str:
    return f"[{f2s(v[0])}, {f2s(v[1])}]"


def kv(key: str, value: str, comment: str = "") -> str:
    line = f"{key} = {value}"
    if comment:
        line = f"{line:<24} # {comment}"
    return line + "\n"


HEADER = """\
# {title}
#
# GENERATED FILE - do not edit by hand. Written by tools/derive_squeezer.py from the
# benchmark's published 30-digit consistent minimal angles (shared/benchmarks/andrews-squeezer.md;
# Hairer & Wanner, Solving ODEs II, sec. VII.7; IVP test set "andrews"; IFToMM A03).
# Regenerate: python3 tools/derive_squeezer.py ; verify: python3 tools/derive_squeezer.py --check
#
# Minimal angles at t = 0 (rad, all velocities zero):
{angles}
#
# Absolute angles: phi1 = beta, phi2 = beta + Theta, phi3 = gamma, phi4 = Phi + delta,
#   phi5 = delta, phi6 = Omega + epsilon, phi7 = epsilon.
# Centres of mass (b = beta, T = Theta, g = gamma, P = Phi, de = delta, O = Omega, ep = epsilon;
#   (xa, ya) = ground A, (xb, yb) = ground B):
#   K1: (ra cos b, ra sin b)
#   K2: (rr cos b - da cos(b+T), rr sin b - da sin(b+T))
#   K3: (xb + sa sin g + sb cos g, yb - sa cos g + sb sin g)
#   K4: (xa + zt cos de + (e-ea) sin(P+de), ya + zt sin de - (e-ea) cos(P+de))
#   K5: (xa + ta cos de - tb sin de, ya + ta sin de + tb cos de)
#   K6: (xa + u sin ep + (zf-fa) cos(O+ep), ya - u cos ep + (zf-fa) sin(O+ep))
#   K7: (xa + ua sin ep - ub cos ep, ya - ua cos ep - ub sin ep)
# evaluated in 50-digit decimal arithmetic and rounded once to the nearest double (printed with
# repr, i.e. round-trip exact). Body-frame attachment points are the benchmark's table, e.g.
# K3: E = (-sb, -(ss-sa)), D = (sd-sb, sa-sc), B = (-sb, sa), computed exactly in decimal.
# Parameters: rr = 0.007, ra = 0.00092, d = 0.028, da = 0.0115, e = 0.02, ea = 0.01421,
#   zf = 0.02, fa = 0.01421, zt = 0.04, ss = 0.035, sa = 0.01874, sb = 0.01043, sc = 0.018,
#   sd = 0.02, ta = 0.02308, tb = 0.00916, u = 0.04, ua = 0.01228, ub = 0.00449 (m).
# The script checks that all 10 revolute joints close at t = 0 (gap < 1e-12 m; in fact ~1e-17 m).

"""


def scene_text(variant: str) -> str:
    com, phi = derive()
    pts = body_points(P)
    bodies = {k: (com[k], phi[k], {n: (float(x), float(y)) for n, (x, y) in pts[k].items()})
              for k in com}
    ground = {k: (float(x), float(y)) for k, (x, y) in GROUND.items()}
    gaps = joint_gaps(bodies, ground, JOINTS)

    if variant == "paper":
        title = "Andrews' squeezer, the paper scenario (Jayakumar & Wasfy, benchmark problem 1)"
        name, t_end = "squeezer", 0.5
        desc = ("Andrews' squeezer (7-link planar mechanism), paper scenario: "
                "torque 0.033 N m for t <= 0.1 s, then 0")
        torque = "{ piecewise = [[0.0, 0.033], [0.1, 0.0]] }"
    elif variant == "testset":
        title = "Andrews' squeezer, the IVP test-set problem 'andrews' (constant drive torque)"
        name, t_end = "squeezer-testset", 0.03
        desc = ("Andrews' squeezer (7-link planar mechanism), IVP test-set problem: "
                "constant torque 0.033 N m, 0 <= t <= 0.03 s")
        torque = "0.033"
    else:
        raise ValueError(variant)

    width = max(len(k) for k in ANGLES)
    angles = "\n".join(f"#   {k:<{width}} = {v}" for k, v in ANGLES.items())
    out = [HEADER.format(title=title, angles=angles)]
    out.append(f"""\
[scene]
name = "{name}"
description = "{desc}"
dimension = 2            # planar
{kv("t_end", f2s(t_end), "s, default end time of a run").rstrip()}
gravity = [0.0, 0.0]     # m/s^2

[ground.points]          # named ground points, world frame, m
""")
    for k, v in ground.items():
        out.append(f"{k} = {vec(v)}\n")
    for i, k in enumerate(("K1", "K2", "K3", "K4", "K5", "K6", "K7"), start=1):
        out.append("\n[[body]]\n")
        out.append(kv("name", f'"{k}"'))
        out.append(kv("mass", f2s(P["m" + str(i)]), "kg"))
        out.append(kv("inertia", f2s(P["I" + str(i)]),
                      "kg m^2 about the centre of mass (planar: scalar)"))
        out.append(kv("position", vec(com[k]), "m, centre of mass, world"))
        out.append(kv("angle", f2s(phi[k]), f"rad, absolute (phi{i})"))
        out.append(kv("velocity", "[0.0, 0.0]", "m/s"))
        out.append(kv("angular_velocity", "0.0", "rad/s"))
        out.append(f"{'[body.points]':<24} # named attachment points in the body frame "
                   "(origin at the centre of mass), m\n")
        for pn, (x, y) in pts[k].items():
            out.append(f"{pn} = {vec((x, y))}\n")
    for jn, b1, p1, b2, p2 in JOINTS:
        out.append(f"""
[[joint]]
name = "{jn}"
type = "revolute"
body1 = "{b1}"
point1 = "{p1}"
body2 = "{b2}"
point2 = "{p2}"
""")
    out.append(f"""
[[spring]]
name = "spring"
body1 = "K3"
point1 = "D"
body2 = "ground"
point2 = "C"
stiffness = {f2s(P['c0'])}       # N/m
damping = 0.0            # N s/m
free_length = {f2s(P['l0'])}    # m

[[torque]]
name = "drive"
body = "K1"
{kv("value", torque, "N m, on K1").rstrip()}
reaction_body = "ground" # the body that takes the reaction torque
""")
    return "".join(out), gaps


FILES = {"squeezer.toml": "paper", "squeezer-testset.toml": "testset"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="verify the committed files equal what would be written (exit 1 if not)")
    ap.add_argument("--out-dir", type=Path, default=SCENE_DIR, help="default: %(default)s")
    args = ap.parse_args(argv)

    status = 0
    for fname, variant in FILES.items():
        text, gaps = scene_text(variant)
        worst_name, worst = max(gaps, key=lambda t: t[1])
        if worst >= CLOSURE_TOL:
            print(f"ERROR: joint {worst_name} does not close: gap {worst:.3e} m", file=sys.stderr)
            return 2
        path = args.out_dir / fname
        if args.check:
            if not path.exists() or path.read_text() != text:
                print(f"{path}: DIFFERS from the derived content (run tools/derive_squeezer.py)")
                status = 1
            else:
                print(f"{path}: up to date (worst joint gap {worst:.2e} m, joint {worst_name})")
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path} (worst joint gap {worst:.2e} m, joint {worst_name})")
    if not args.check:
        print("joint gaps (m): " + ", ".join(f"{n} {g:.1e}" for n, g in gaps))
    return status


if __name__ == "__main__":
    sys.exit(main())
