"""Speed against error on real robots: twinbody (both paths) beside MuJoCo RK4 on the same MJCF.

    python benchmarks/bench_models.py [--quick]    # writes benchmarks/models.md

Models from example-robot-data (the test extra): the Franka panda arm (7 revolute joints and two
prismatic fingers, fixed base) and the solo12 quadruped (12 revolute joints, floating base). Each
URDF is compiled by MuJoCo's own URDF reader (geometry, limits, damping and mimic tags stripped:
twinbody does not model them, so neither run may) and saved as MJCF; a motor is added on every
joint, contacts are off. twinbody imports that MJCF (twinbody.importers.load_mjcf), so both run
the same model.

twinbody's MBD path runs with its default options and with the fastest found here (MBD above).

Motion: 1 s from INITIAL (panda's ready pose, solo12 crouched, at rest) under gravity with
constant controls (TORQUE on every revolute joint, the fingers free): MuJoCo can then step with mj_step(m, d, nstep) between outputs (no Python
per step). Reference: MuJoCo RK4 at dt 1e-5 (its difference to dt 2e-5 is printed: a fourth-order
method's error is 1/15 of it). Error: max over the 0.05 s output grid of |q - q_ref| over the joint
coordinates (rad, m; the floating base's position too). CPU: process time around the solve only,
median of REPEATS runs. Ratio: twinbody MBD CPU at MuJoCo's error (log-log interpolation along
the MBD curve) over MuJoCo's CPU, per MuJoCo step size; measured in one process.
"""
from __future__ import annotations

import re
import sys
import tempfile
import time
import warnings
from importlib.metadata import distribution
from pathlib import Path

import mujoco
import numpy as np

import twinbody as tb

ROBOTS = distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")
MODELS = {"panda": ("panda_description/urdf/panda.urdf", False), "solo12": ("solo_description/robots/solo12.urdf", True)}
# initial joint positions (MuJoCo qpos convention) and constant joint torques (N m), by joint name
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]  # panda's "ready" pose (q = 0 is upright: unstable)
INITIAL = {"panda": {**{f"panda_joint{k + 1}": v for k, v in enumerate(READY)},
                     "panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
           "solo12": {**{f"{leg}_HFE": 0.8 for leg in ("FL", "FR", "HL", "HR")},
                      **{f"{leg}_KFE": -1.6 for leg in ("FL", "FR", "HL", "HR")}}}
TORQUE = {"panda": 0.05, "solo12": 0.02}
# the MBD path as a user gets it, and its fastest options here: index-1 with our sparse LU (measured on
# the panda at rtol 1e-8, 0.25 s against 0.44 s for the default), and index-1 with the block
# elimination of the kinematic unknowns (eigen-schur) and atol = 1e-2 rtol ("atol_rtol": the default
# atol, rtol x the length scale, limits the panda's accuracy: at rtol 1e-9 4.5e-5 rad against 3.8e-6)
MBD = {"twinbody MBD": {}, "twinbody MBD index1 eigen-sparse": {"formulation": "index1", "linear_solver": "eigen-sparse"},
       "twinbody MBD index1 eigen-schur atol 1e-2 rtol": {"formulation": "index1", "linear_solver": "eigen-schur",
                                                          "atol_rtol": 1e-2},
       # and with the first-order Newton matrix (benchmarks/native_ida.md, "The first-order Newton matrix")
       "twinbody MBD index1 eigen-schur atol 1e-2 rtol first-order": {"formulation": "index1",
                                                                      "linear_solver": "eigen-schur",
                                                                      "atol_rtol": 1e-2, "jacobian": "first-order"}}
T_END = 1.0
T_OUT = np.linspace(0.0, T_END, 21)
REPEATS = 3


def mjcf_from_urdf(urdf: Path, free: bool, out: Path) -> Path:
    text = urdf.read_text()
    for tag in ("visual", "collision", "transmission", "gazebo"):
        text = re.sub(rf"<{tag}\b.*?</{tag}>", "", text, flags=re.S)
    for tag in ("limit", "dynamics", "mimic", "safety_controller", "calibration"):
        text = re.sub(rf"<{tag}\b[^>]*/>", "", text, flags=re.S)
    text = text.replace("</robot>", '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco></robot>')
    stripped = out.with_suffix(".urdf")
    stripped.write_text(text)
    m = mujoco.MjModel.from_xml_path(str(stripped))
    xml = out.with_suffix(".xml")
    mujoco.mj_saveLastXML(str(xml), m)
    s = xml.read_text()
    if free:
        root = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, 1)
        i = s.index(f'<body name="{root}"')
        j = s.index(">", i) + 1
        s = s[:j] + '\n      <freejoint name="root_joint"/>' + s[j:]
    motors = "".join(f'<motor name="m_{m.joint(i).name}" joint="{m.joint(i).name}"/>' for i in range(m.njnt))
    s = s.replace("</mujoco>", f'<option><flag contact="disable"/></option><actuator>{motors}</actuator></mujoco>')
    xml.write_text(s)
    return xml


def control(model: str, joint: str) -> float:
    """TORQUE on every revolute joint; the fingers (prismatic) free."""
    return 0.0 if "finger" in joint else TORQUE[model]


def mujoco_run(name: str, xml: Path, dt: float):
    """(q on T_OUT (n, nq), CPU s) of MuJoCo RK4 at step dt from INITIAL, constant controls."""
    m = mujoco.MjModel.from_xml_path(str(xml))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt
    d = mujoco.MjData(m)
    for joint, value in INITIAL[name].items():
        d.qpos[m.jnt_qposadr[m.joint(joint).id]] = value
    d.ctrl[:] = [control(name, m.joint(int(m.actuator_trnid[i, 0])).name) for i in range(m.nu)]
    n = int(round((T_OUT[1] - T_OUT[0]) / dt))
    out = [d.qpos.copy()]
    c0 = time.process_time()
    for _ in range(len(T_OUT) - 1):
        mujoco.mj_step(m, d, nstep=n)
        out.append(d.qpos.copy())
    return np.array(out), time.process_time() - c0


def coordinates(m, q: np.ndarray) -> np.ndarray:
    """The compared coordinates from MuJoCo's qpos: hinge and slide values, a free joint's position."""
    cols = []
    for i in range(m.njnt):
        a = m.jnt_qposadr[i]
        cols += list(range(a, a + 3)) if m.jnt_type[i] == 0 else [a] if m.jnt_type[i] in (2, 3) else []
    return q[:, cols]


def twinbody_coordinates(m, scene, res) -> np.ndarray:
    cols = []
    for i in range(m.njnt):
        name = m.joint(i).name
        if m.jnt_type[i] == 0:
            cols.append(scene.joint_space.joint_positions(res, name)[:, :3])
        else:
            cols.append(res.joint(name).coordinates[:, :1])
    return np.hstack(cols)


def median_run(fn):
    runs = [fn() for _ in range(REPEATS)]
    return runs[0][0], float(np.median([r[1] for r in runs]))


def bench_model(name: str, quick: bool, tmp: Path) -> dict:
    urdf, free = MODELS[name]
    xml = mjcf_from_urdf(Path(ROBOTS / urdf), free, tmp / name)
    m = mujoco.MjModel.from_xml_path(str(xml))
    ref_q, _ = mujoco_run(name, xml, 1e-5)
    check_q, _ = mujoco_run(name, xml, 2e-5)
    ref = coordinates(m, ref_q)
    ref_err = float(np.max(np.abs(coordinates(m, check_q) - ref)))
    rows = []
    for dt in ([2e-3, 1e-3] if quick else [4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4]):
        q, cpu = median_run(lambda: mujoco_run(name, xml, dt))
        rows.append(("MuJoCo RK4", f"dt {dt:g}", float(np.max(np.abs(coordinates(m, q) - ref))), cpu))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.ModelImportWarning)
        scene = tb.importers.load_mjcf(xml, positions=INITIAL[name],
                                       controls={f"m_{m.joint(i).name}": control(name, m.joint(i).name)
                                                 for i in range(m.njnt) if m.jnt_type[i] != 0})
    for label, opts in MBD.items():
        for rtol in ([1e-5, 1e-7] if quick else [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9]):
            def run(rtol=rtol, opts=opts):
                kw = {k: v for k, v in opts.items() if k != "atol_rtol"}
                if "atol_rtol" in opts:
                    kw["atol"] = opts["atol_rtol"] * rtol
                res = tb.simulate(scene, "mbd", rtol=rtol, output_times=T_OUT, t_end=T_END, **kw)
                return res, res.stats["cpu_time"]
            res, cpu = median_run(run)
            rows.append((label, f"rtol {rtol:g}", float(np.max(np.abs(twinbody_coordinates(m, scene, res) - ref))), cpu))
    for dt in ([2e-5] if quick else [4e-5, 2e-5, 1e-5]):
        def run(dt=dt):
            res = tb.simulate(scene, "fe", dt=dt, output_times=T_OUT, t_end=T_END)
            return res, res.stats["cpu_time"]
        try:
            res, cpu = median_run(run)
            err = float(np.max(np.abs(twinbody_coordinates(m, scene, res) - ref)))
        except tb.TwinbodyError as e:
            err, cpu = float("nan"), float("nan")
            print(f"  FE dt {dt:g}: {str(e).splitlines()[0][:120]}", file=sys.stderr)
        rows.append(("twinbody FE", f"dt {dt:g}", err, cpu))
    ratios = []
    for s, setting, e, c in rows:
        if s != "MuJoCo RK4":
            continue
        at = []
        for label in MBD:
            curve = sorted((x, y) for s2, _, x, y in rows if s2 == label and np.isfinite(x) and x > 0)
            es, cs = np.log([x[0] for x in curve]), np.log([x[1] for x in curve])
            at.append(float(np.exp(np.interp(np.log(e), es, cs))) if es[0] <= np.log(e) <= es[-1] else float("nan"))
        ratios.append((setting, e, c, *at, *(a / c for a in at)))
    return {"name": name, "free": free, "nq": m.nq, "nv": m.nv, "nbody": len(scene.bodies), "ref_err": ref_err,
            "rows": rows, "ratios": ratios}


def report(results: list[dict]) -> str:
    out = ["# Real robots: twinbody beside MuJoCo RK4 on the same MJCF", "",
           f"`python benchmarks/bench_models.py` ({time.strftime('%Y-%m-%d')}); see its docstring for the setup. "
           f"CPU: median of {REPEATS}, process time of the solve; the machine is shared, so compare within a table.", ""]
    for r in results:
        out += [f"## {r['name']} ({'floating base, ' if r['free'] else ''}{r['nbody']} bodies, nq {r['nq']}, "
                f"nv {r['nv']})", "",
                f"Reference MuJoCo RK4 dt 1e-5; its difference to dt 2e-5: {r['ref_err']:.2g}.", "",
                "| solver | setting | max error (rad, m) | CPU s |", "|---|---|---:|---:|"]
        out += [f"| {s} | {setting} | {e:.3g} | {c:.4g} |" for s, setting, e, c in r["rows"]]
        out += ["", "| MuJoCo RK4 | its error | its CPU s | " + " | ".join(f"{k} CPU at that error" for k in MBD)
                + " | " + " | ".join(f"ratio {k} / MuJoCo" for k in MBD) + " |",
                "|---|---:|---:|" + "---:|" * (2 * len(MBD))]
        out += [f"| {x[0]} | {x[1]:.3g} | {x[2]:.4g} | " + " | ".join(f"{v:.4g}" for v in x[3:3 + len(MBD)]) + " | "
                + " | ".join(f"{v:.3g}" for v in x[3 + len(MBD):]) + " |" for x in r["ratios"]]
        out.append("")
        out.append("Ratios only where MuJoCo's error lies inside the MBD curve's range (else nan).")
        out.append("")
    return "\n".join(out)


def main() -> None:
    quick = "--quick" in sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        results = [bench_model(n, quick, Path(tmp)) for n in MODELS]
    text = report(results)
    print(text)
    if not quick:
        (Path(__file__).parent / "models.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
