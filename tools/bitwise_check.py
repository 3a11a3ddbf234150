"""Before/after check of a refactor that must not change results: every built-in scene on both
paths (short runs), each Result array saved (``save``) or compared with == to a saved file
(``compare``). Bit-identical is the bar: a restructure that keeps the floating-point operations and
their order keeps every bit.

    python tools/bitwise_check.py save /tmp/before.npz
    python tools/bitwise_check.py compare /tmp/before.npz
"""
from __future__ import annotations

import sys
from importlib import resources

import numpy as np

import twinbody as tb

# per scene: (t_end, FE dt); short so that the check runs in about a minute
RUNS = {"bricard": (0.05, 1e-5), "four-bar-chain": (0.05, 1e-4), "pendulum": (0.2, 1e-3),
        "robot": (0.05, 3.75e-5), "robot-servo": (0.05, 3.75e-5), "slider-crank": (0.05, 1e-5),
        "squeezer": (0.002, 4e-6), "squeezer-testset": (0.002, 4e-6)}
GENERIC = ("robot", "bricard", "slider-crank")  # also with every joint on the FE path's generic rows
# MBD runs through drive laws' jumps (IDA restarted there: IdaNative::restart), end times
RESTARTS = {"robot": 2.0, "squeezer": 0.15}


def arrays(res, prefix: str) -> dict[str, np.ndarray]:
    out = {f"{prefix}/t": np.asarray(res.t)}
    for name in res.names["bodies"]:
        b = res.body(name)
        for f in ("position", "velocity", "acceleration", "angle", "angular_velocity", "orientation"):
            x = getattr(b, f, None)
            if x is not None:
                out[f"{prefix}/body {name}.{f}"] = np.asarray(x)
    for name in res.names["joints"]:
        j = res.joint(name)
        for f in ("force", "torque", "coordinates", "violation"):
            x = getattr(j, f, None)
            if x is not None:
                out[f"{prefix}/joint {name}.{f}"] = np.asarray(x)
    for f in ("kinetic", "potential", "work", "dissipated"):
        x = getattr(res.energy, f, None)
        if x is not None:
            out[f"{prefix}/energy.{f}"] = np.asarray(x)
    return out


def run_all() -> dict[str, np.ndarray]:
    out = {}
    names = sorted(p.name[:-5] for p in resources.files("twinbody.scenes").iterdir() if p.name.endswith(".toml"))
    for name in names:
        t_end, dt = RUNS.get(name, (0.05, 1e-5))
        T = np.linspace(0, t_end, 11)
        runs = {"mbd": {}, "fe": {"dt": dt}} | ({"fe-generic": {"dt": dt, "generic": True}} if name in GENERIC else {})
        for label, opts in runs.items():
            res = tb.simulate(name, label[:3].rstrip("-"), t_end=t_end, output_times=T, **opts)
            out.update(arrays(res, f"{name}/{label}"))
            print(name, label, "ok", flush=True)
    for name, t_end in RESTARTS.items():
        res = tb.simulate(name, "mbd", t_end=t_end, output_times=np.linspace(0, t_end, 11), energy="off")
        assert res.stats["reinitializations"] > 0, name
        out.update(arrays(res, f"{name}/mbd-restarts"))
        print(name, "mbd through its restarts ok", flush=True)
    return out


def main(argv: list[str]) -> int:
    mode, path = argv[1], argv[2]
    now = run_all()
    if mode == "save":
        np.savez(path, **now)
        print(f"{len(now)} arrays saved to {path}")
        return 0
    before = dict(np.load(path))
    new = sorted(set(now) - set(before))  # runs added to this tool after the file was saved
    bad = [k for k in sorted(before)
           if k not in now or before[k].shape != now[k].shape or not np.array_equal(before[k], now[k], equal_nan=True)]
    for k in bad:
        print("DIFFERS:", k)
    print(f"{len(now)} arrays, {len(bad)} differ" + (f"; {len(new)} not in the saved file (new runs)" if new else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
