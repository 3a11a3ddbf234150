"""The cost of a controller in a Python loop (tb.Simulation) against the same controller as a state
law (evaluated in C++), on the PD-servoed pendulum of tests/test_state_laws.py.

* FE, per step: a loop that reads the state and sets the input every step (sim.state.q,
  sim.set_input, sim.step(1)) against a plain run of the state law ``-20*(q('hinge') - 0.05)``
  over the same steps (the two give the same positions bit for bit); the difference over the
  number of steps is the loop's cost per step.
* MBD, per restart: a loop sampling every Ts (set_input, advance) against a run of the continuous
  state law over the same time; the difference over the number of samples is the cost per
  sample (a restart of IDA with fresh accelerations and multipliers, and its first steps).

Process CPU time, medians over --repeats, in one process (ratios against the law runs).

    python benchmarks/simulation.py [--repeats 5] [--out benchmarks/simulation.md]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import twinbody as tb

DT, STEPS = 1e-4, 5000
T_END, SAMPLES = 1.0, 200
LAW = "-20*(q('hinge') - 0.05) - 1*qd('hinge')"


def pendulum(value, t_end):
    s = tb.Scene("pd-pendulum", gravity=[0.0, -9.81], t_end=t_end, output_interval=t_end)
    s.add_ground_point("P", [0.0, 0.0])
    s.add_body("bar", mass=1.0, inertia=1.0 / 12.0, position=[0.0, -0.5], points={"top": [0.0, 0.5]})
    s.add_revolute("hinge", "ground", "P", "bar", "top")
    s.add_actuator("servo", "hinge", "torque", value)
    return s


def cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def fe_law():
    tb.simulate(pendulum(LAW, STEPS * DT), method="fe", dt=DT, output_times=[0.0, STEPS * DT])


def fe_loop():
    sim = tb.Simulation(pendulum({"input": 0.0}, STEPS * DT), method="fe", dt=DT)
    for _ in range(STEPS):
        st = sim.state
        sim.set_input("servo", -20 * (st.q("hinge") - 0.05) - st.qd("hinge"))
        sim.step(1)
    sim.result()


def mbd_law():
    tb.simulate(pendulum(LAW, T_END), method="mbd", rtol=1e-6, output_times=[0.0, T_END])


def mbd_loop():
    sim = tb.Simulation(pendulum({"input": 0.0}, T_END), method="mbd", rtol=1e-6)
    for k in range(1, SAMPLES + 1):
        st = sim.state
        sim.set_input("servo", -20 * (st.q("hinge") - 0.05) - st.qd("hinge"))
        sim.advance(to=T_END * k / SAMPLES)
    sim.result()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    for f in (fe_law, fe_loop, mbd_law, mbd_loop):  # warm-up (compiled scenes, imports)
        f()
    runs = {f.__name__: statistics.median(cpu(f) for _ in range(a.repeats)) for f in (fe_law, fe_loop, mbd_law, mbd_loop)}
    fe_step = (runs["fe_loop"] - runs["fe_law"]) / STEPS
    mbd_sample = (runs["mbd_loop"] - runs["mbd_law"]) / SAMPLES
    lines = [
        "# A Python loop against a state law (benchmarks/simulation.py)",
        "",
        f"PD-servoed pendulum, process CPU, medians of {a.repeats}:",
        "",
        "| run | CPU [s] |",
        "|---|---|",
        f"| FE state law, {STEPS} steps of {DT:g} s | {runs['fe_law']:.4f} |",
        f"| FE Python loop, set every step | {runs['fe_loop']:.4f} |",
        f"| MBD state law, {T_END:g} s at rtol 1e-6 | {runs['mbd_law']:.4f} |",
        f"| MBD Python loop, {SAMPLES} samples (a restart each) | {runs['mbd_loop']:.4f} |",
        "",
        f"FE: the loop costs {1e6 * fe_step:.1f} us per step more than the law "
        f"({runs['fe_loop'] / runs['fe_law']:.0f} x the law run).",
        f"MBD: {1e3 * mbd_sample:.2f} ms per sample (restart) more than the law "
        f"({runs['mbd_loop'] / runs['mbd_law']:.1f} x the law run).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
