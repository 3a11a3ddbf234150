"""Speed against error on real robots: twinbody (both paths) beside MuJoCo RK4 on the same MJCF and
Drake on the same URDF.

    python benchmarks/bench_models.py [--quick]    # writes benchmarks/models.md

Models from example-robot-data (the test extra): the Franka panda arm (7 revolute joints and two
prismatic fingers, fixed base) and the solo12 quadruped (12 revolute joints, floating base). Each
URDF is compiled by MuJoCo's own URDF reader (geometry, limits, damping and mimic tags stripped:
twinbody does not model them, so neither run may) and saved as MJCF; a motor is added on every
joint, contacts are off. twinbody imports that MJCF (twinbody.importers.load_mjcf), so both run
the same model.

twinbody's MBD path runs with its default options and with the fastest found here (MBD above).

Drake (the peers extra, when installed) loads the same stripped URDF with its own parser
(pydrake's Parser: a MultibodyPlant in continuous time, minimal coordinates; the fixed base's root
link welded to the world, the floating one free) and applies the same constant joint torques
through the plant's applied-generalized-force port; its integrators at fixed steps (RK5, BS3, as
on the robot: benchmarks/peers.md) and error-controlled RK3, built before the clock starts.

Motion: 1 s from INITIAL (panda's ready pose, solo12 crouched, at rest) under gravity with
constant controls (TORQUE on every revolute joint, the fingers free): MuJoCo can then step with mj_step(m, d, nstep) between outputs (no Python
per step). Reference: MuJoCo RK4 at dt 1e-5 (its difference to dt 2e-5 is printed: a fourth-order
method's error is 1/15 of it). Error: max over the 0.05 s output grid of |q - q_ref| over the joint
coordinates (rad, m; the floating base's position too). CPU: process time around the solve only,
median of REPEATS runs. Ratio: twinbody MBD CPU at a peer's error (log-log interpolation along
the MBD curve) over the peer's CPU, per peer setting; measured in one process.

The URDF section (the panda; fixed base: the oracle's): the URDF stripped alike but keeping its
joint limits (URDF readers require them; none of the continuous-time models here enforces them),
Drake reading it with its parser, twinbody with its URDF importer, and the reference Pinocchio's
ABA on it integrated by DOP853 at 1e-12 (tests/oracles/joint_space.py), independent of both.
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
from twinbody import peers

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
PEERS = ("MuJoCo", "Drake")  # the rows that are peers (the ratio table)
T_END = 1.0
T_OUT = np.linspace(0.0, T_END, 21)
REPEATS = 3


def strip(text: str, keep_limits: bool = False) -> str:
    """A URDF's text without what neither twinbody nor the peers here model (geometry, transmissions,
    damping and friction, mimic tags; the joint limits too unless keep_limits)."""
    for tag in ("visual", "collision", "transmission", "gazebo"):
        text = re.sub(rf"<{tag}\b.*?</{tag}>", "", text, flags=re.S)
    for tag in ("dynamics", "mimic", "safety_controller", "calibration") + (() if keep_limits else ("limit",)):
        text = re.sub(rf"<{tag}\b[^>]*/>", "", text, flags=re.S)
    return text


def mjcf_from_urdf(urdf: Path, free: bool, out: Path) -> Path:
    text = strip(urdf.read_text())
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


def stripped_urdf(urdf: Path, out: Path) -> Path:
    """The URDF without what neither twinbody nor the peers here model (as mjcf_from_urdf strips it),
    but its joint limits (which URDF readers require of revolute joints, and none of the three
    continuous-time models here enforces)."""
    out = out.with_name(out.name + "-drake.urdf")
    out.write_text(strip(urdf.read_text(), keep_limits=True))
    return out


# Drake's settings: (integrator, fixed step or None, target accuracy or None)
DRAKE = [("RK5", 1e-2, None), ("RK5", 5e-3, None), ("RK5", 2e-3, None), ("BS3", 5e-3, None), ("BS3", 2e-3, None),
         ("BS3", 1e-3, None), ("RK3", None, 1e-6), ("RK3", None, 1e-8)]


def drake_solver(name: str, urdf: Path, root: str, names: list[str], setting):
    """(label, setting text, solve): solve() -> (the positions of the 1-dof joints ``names`` on T_OUT,
    CPU s) of Drake at ``setting`` on the URDF as Drake's parser reads it, the link ``root`` welded
    to the world, from INITIAL with constant controls; the plant and simulator built here, once."""
    from pydrake.all import MultibodyPlant, Parser, Simulator
    from pydrake.multibody.tree import JointIndex

    integrator, h, accuracy = setting
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(urdf))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(root))
    plant.Finalize()
    joints = {plant.get_joint(JointIndex(i)).name(): plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())}
    sim = Simulator(plant)
    ctx = sim.get_mutable_context()
    tau = np.zeros(plant.num_velocities())
    for jname, jt in joints.items():
        if jt.type_name() == "revolute":
            tau[jt.velocity_start()] = control(name, jname)
    plant.get_applied_generalized_force_input_port().FixValue(ctx, tau)
    q0 = plant.GetPositions(ctx).copy()
    for jname, value in INITIAL[name].items():
        q0[joints[jname].position_start()] = value
    peers.module("drake").set_integrator(sim, integrator, h, accuracy)
    cols = [joints[n].position_start() for n in names]

    def solve():
        ctx.SetTime(0.0)
        plant.SetPositions(ctx, q0)
        plant.SetVelocities(ctx, np.zeros(plant.num_velocities()))
        sim.Initialize()
        out = [plant.GetPositions(ctx)[cols]]
        c0 = time.process_time()
        for t in T_OUT[1:]:
            sim.AdvanceTo(float(t))
            out.append(plant.GetPositions(ctx)[cols])
        return np.array(out), time.process_time() - c0

    return f"Drake {integrator}", (f"h {h:g}" if h is not None else f"accuracy {accuracy:g}"), solve


def bench_urdf(name: str, quick: bool, tmp: Path) -> dict:
    """twinbody (its URDF importer) and Drake (its URDF parser) on the same stripped URDF of a
    fixed-base robot, against the joint-space oracle (tests/oracles/joint_space.py: Pinocchio's
    ABA on that URDF, DOP853 at 1e-12); the same rows and ratios as bench_model's."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from oracles import joint_space
    import pinocchio as pin

    urdf = stripped_urdf(Path(ROBOTS / MODELS[name][0]), tmp / name)
    pm = pin.buildModelFromUrdf(str(urdf))
    names = [n for n, *_ in joint_space.joints(pm)]
    q0 = np.array([INITIAL[name].get(n, 0.0) for n in names])
    tau = np.array([0.0 if joint_space.is_prismatic(pm, n) else control(name, n) for n in names])
    ref = joint_space.simulate(pm, q0, np.zeros(len(names)), lambda t: tau, T_OUT).q
    rows = []
    for setting in ([("RK5", 5e-3, None), ("BS3", 2e-3, None)] if quick else DRAKE):
        label, text, solve = drake_solver(name, urdf, ROOT[name], names, setting)
        q, cpu = median_run(solve)
        rows.append((label, text, float(np.max(np.abs(q - ref))), cpu))
    scene = tb.importers.load_urdf(urdf, positions=INITIAL[name])
    for n in names:
        if not joint_space.is_prismatic(pm, n):
            scene.add_actuator(f"m_{n}", n, "torque", control(name, n))
    rows += mbd_rows(tb.compile_scene(scene), quick,
                     lambda res: np.max(np.abs(np.column_stack([res.joint(n).coordinates[:, 0] for n in names]) - ref)))
    return {"name": f"{name} from its URDF (Drake's parser, twinbody's importer; the Pinocchio oracle)",
            "free": False, "nq": pm.nq, "nv": pm.nv, "nbody": len(scene.bodies), "ref_err": None, "rows": rows,
            "ratios": ratios_of(rows)}


ROOT = {"panda": "panda_link0"}  # the URDF's root link (welded to the world)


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


def mbd_rows(cs, quick: bool, error) -> list:
    """(label, setting, error(res), CPU) of the MBD settings (MBD) over the rtols, compiled scene cs."""
    rows = []
    for label, opts in MBD.items():
        for rtol in ([1e-5, 1e-7] if quick else [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9]):
            def run(rtol=rtol, opts=opts):
                kw = {k: v for k, v in opts.items() if k != "atol_rtol"}
                if "atol_rtol" in opts:
                    kw["atol"] = opts["atol_rtol"] * rtol
                res = tb.simulate(cs, "mbd", rtol=rtol, output_times=T_OUT, t_end=T_END, **kw)
                return res, res.stats["cpu_time"]
            res, cpu = median_run(run)
            rows.append((label, f"rtol {rtol:g}", float(error(res)), cpu))
    return rows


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
    cs = tb.compile_scene(scene)  # (once, as each peer's model is built once)
    rows += mbd_rows(cs, quick, lambda res: np.max(np.abs(twinbody_coordinates(m, scene, res) - ref)))
    for dt in ([2e-5] if quick else [4e-5, 2e-5, 1e-5]):
        def run(dt=dt):
            res = tb.simulate(cs, "fe", dt=dt, output_times=T_OUT, t_end=T_END)
            return res, res.stats["cpu_time"]
        try:
            res, cpu = median_run(run)
            err = float(np.max(np.abs(twinbody_coordinates(m, scene, res) - ref)))
        except tb.TwinbodyError as e:
            err, cpu = float("nan"), float("nan")
            print(f"  FE dt {dt:g}: {str(e).splitlines()[0][:120]}", file=sys.stderr)
        rows.append(("twinbody FE", f"dt {dt:g}", err, cpu))
    return {"name": name, "free": free, "nq": m.nq, "nv": m.nv, "nbody": len(scene.bodies), "ref_err": ref_err,
            "rows": rows, "ratios": ratios_of(rows)}


def ratios_of(rows: list) -> list:
    """Per peer row: (setting, its error, its CPU, each MBD setting's CPU at that error (log-log
    interpolation along its curve, nan outside it), and their ratios to the peer's CPU)."""
    ratios = []
    for s, setting, e, c in rows:
        if not s.startswith(PEERS) or not np.isfinite(e):
            continue
        at = []
        for label in MBD:
            curve = sorted((x, y) for s2, _, x, y in rows if s2 == label and np.isfinite(x) and x > 0)
            es, cs = np.log([x[0] for x in curve]), np.log([x[1] for x in curve])
            at.append(float(np.exp(np.interp(np.log(e), es, cs))) if es[0] <= np.log(e) <= es[-1] else float("nan"))
        ratios.append((f"{s} {setting}", e, c, *at, *(a / c for a in at)))
    return ratios


def report(results: list[dict]) -> str:
    out = ["# Real robots: twinbody beside MuJoCo RK4 on the same MJCF and Drake on the same URDF", "",
           f"`python benchmarks/bench_models.py` ({time.strftime('%Y-%m-%d')}); see its docstring for the setup. "
           f"CPU: median of {REPEATS}, process time of the solve; the machine is shared, so compare within a table.", ""]
    for r in results:
        out += [f"## {r['name']} ({'floating base, ' if r['free'] else ''}{r['nbody']} bodies, nq {r['nq']}, "
                f"nv {r['nv']})", "",
                (f"Reference MuJoCo RK4 dt 1e-5; its difference to dt 2e-5: {r['ref_err']:.2g}." if r["ref_err"] is not None
                 else "Reference: Pinocchio's ABA on the same URDF, DOP853 at rtol = atol = 1e-12."), "",
                "| solver | setting | max error (rad, m) | CPU s |", "|---|---|---:|---:|"]
        out += [f"| {s} | {setting} | {e:.3g} | {c:.4g} |" for s, setting, e, c in r["rows"]]
        out += ["", "| peer setting | its error | its CPU s | " + " | ".join(f"{k} CPU at that error" for k in MBD)
                + " | " + " | ".join(f"ratio {k} / peer" for k in MBD) + " |",
                "|---|---:|---:|" + "---:|" * (2 * len(MBD))]
        out += [f"| {x[0]} | {x[1]:.3g} | {x[2]:.4g} | " + " | ".join(f"{v:.4g}" for v in x[3:3 + len(MBD)]) + " | "
                + " | ".join(f"{v:.3g}" for v in x[3 + len(MBD):]) + " |" for x in r["ratios"]]
        out.append("")
        out.append("Ratios only where the peer's error lies inside the MBD curve's range (else nan).")
        out.append("")
    return "\n".join(out)


def main() -> None:
    quick = "--quick" in sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        results = [bench_model(n, quick, Path(tmp)) for n in MODELS]
        if peers.module("drake").available():
            results.append(bench_urdf("panda", quick, Path(tmp)))
    text = report(results)
    print(text)
    if not quick:
        (Path(__file__).parent / "models.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
