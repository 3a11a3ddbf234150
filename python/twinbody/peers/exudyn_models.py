"""Exudyn (pip ``exudyn``) models of the squeezer (both scenarios) and the robot, in redundant
coordinates with constraints, solved by Exudyn's generalized-alpha (spectral radius 0.9, index 3,
modified Newton at relative tolerance 1e-8, absolute 1e-10) at a fixed step.

* Squeezer: 7 NodeRigidBody2D + ObjectRigidBody2D, the 10 revolute joints as
  ObjectJointRevolute2D on body-position markers, ObjectConnectorSpringDamper D-C, LoadTorqueVector
  on K1 (21 ODE2 coordinates, 20 algebraic, 1 degree of freedom). The 0.5 s scenario's torque
  switch-off at 0.1 s is a restart: two SolveDynamic calls, the end state copied.
* Robot: Euler-parameter bodies (NodeRigidBodyEP), the cylindrical joints as ObjectJointGeneric
  (one translation and one rotation free), the revolute joint at P likewise; the drives as loads
  (F1Z, L1Z in world z on body 1; F2Y along body 1's y on body 2 and its reaction on body 1; L3X
  about body 2's x on body 3 and its reaction on body 2). The law jumps need a restart (three
  SolveDynamic calls, the end state copied): stepped across, the error grows 1e2-3e5 times (O(h)
  from the algorithmic accelerations). The time-dependent laws (L1Z, F2Y) are symbolic load
  user functions (evaluated in C++); outputs by sensors every 0.05 s.
"""
from __future__ import annotations

import numpy as np

from . import (GRAVITY, ROBOT_BREAKS, ROBOT_C, ROBOT_INERTIAS, ROBOT_L, ROBOT_MASSES, ROBOT_Q0, PeerRun, end_time,
               planar_scene, point_of, robot_grid, robot_laws)

SETTINGS = {
    "squeezer-testset": [("GA", 3e-6), ("GA", 1e-5)],
    "squeezer": [("GA", 1e-5)],
    "robot": [("GA", 1e-2), ("GA", 1e-3)],
}


def available() -> bool:
    try:
        import exudyn  # noqa: F401
    except ImportError:
        return False
    return True


def _settings(exu, h: float, t0: float, t1: float, out_dt: float):
    s = exu.SimulationSettings()
    ti = s.timeIntegration
    ti.startTime, ti.endTime = t0, t1
    ti.numberOfSteps = max(1, int(round((t1 - t0) / h)))
    ti.automaticStepSize = False
    ti.adaptiveStep = False
    ti.verboseMode = 0
    ti.generalizedAlpha.spectralRadius = 0.9
    ti.generalizedAlpha.useIndex2Constraints = False
    ti.newton.useModifiedNewton = True
    ti.newton.relativeTolerance = 1e-8
    ti.newton.absoluteTolerance = 1e-10
    s.solution.file.write = False
    s.solution.sensors.writePeriod = out_dt
    s.show.computationTime = False
    s.show.statistics = False
    return s


def _restart(exu, mbs):
    """The current state becomes the next SolveDynamic's initial state."""
    mbs.systemData.SetSystemState(mbs.systemData.GetSystemState(), configuration=exu.ConfigurationType.Initial)


def build(scene: str, setting, t_end: float | None = None):
    import exudyn as exu
    import exudyn.itemInterface as ei

    _, h = setting
    t_end = end_time(scene, t_end)
    label = f"Exudyn generalized-alpha h {h:g}"
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    if scene == "robot":
        return _robot(exu, ei, sc, mbs, h, t_end, label)
    sc_, bodies, tree, loops = planar_scene(scene)
    ground = mbs.AddObject(ei.ObjectGround())
    nodes, objs = {}, {}
    for name, b in bodies.items():
        n = mbs.AddNode(ei.NodeRigidBody2D(referenceCoordinates=[*b.position, b.angle]))
        o = mbs.AddObject(ei.ObjectRigidBody2D(mass=float(b.mass), inertia=float(b.inertia), nodeNumber=n))
        nodes[name], objs[name] = n, o

    def marker(body, point):
        p = point_of(sc_, bodies, body, point)
        return mbs.AddMarker(ei.MarkerBodyPosition(bodyNumber=ground if body == "ground" else objs[body],
                                                   localPosition=[*p, 0.0]))
    for j in sc_.joints:
        mbs.AddObject(ei.ObjectJointRevolute2D(markerNumbers=[marker(j.body1, j.point1), marker(j.body2, j.point2)]))
    spr = sc_.springs[0]
    mbs.AddObject(ei.ObjectConnectorSpringDamper(markerNumbers=[marker(spr.body1, spr.point1),
                                                               marker(spr.body2, spr.point2)],
                                                stiffness=spr.stiffness, damping=spr.damping,
                                                referenceLength=spr.free_length))
    mk = mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=objs["K1"], localPosition=[0.0, 0.0, 0.0]))
    load = mbs.AddLoad(ei.LoadTorqueVector(markerNumber=mk, loadVector=[0.0, 0.0, 0.033]))
    out_dt = 1e-3 if scene == "squeezer-testset" else 1e-2
    sens = mbs.AddSensor(ei.SensorNode(nodeNumber=nodes["K1"], storeInternal=True, writeToFile=False,
                                       outputVariableType=exu.OutputVariableType.Coordinates))
    mbs.Assemble()
    phi0 = float(bodies["K1"].angle)
    init = mbs.systemData.GetSystemState(configuration=exu.ConfigurationType.Initial)
    cuts = [0.0] + ([0.1] if scene == "squeezer" and t_end > 0.1 else []) + [t_end]

    def solve():
        mbs.systemData.SetSystemState(init, configuration=exu.ConfigurationType.Initial)
        T, Y = [], []
        for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            mbs.SetLoadParameter(load, "loadVector", [0.0, 0.0, 0.033 if (scene == "squeezer-testset" or a < 0.1) else 0.0])
            exu.SolveDynamic(mbs, _settings(exu, h, a, b, out_dt))
            d = mbs.GetSensorStoredData(sens)
            T.append(d[:, 0] if i == 0 else d[1:, 0])
            Y.append(d[:, 3] if i == 0 else d[1:, 3])
            _restart(exu, mbs)
        return PeerRun("exudyn", label, np.concatenate(T), phi0 + np.concatenate(Y)[:, None],
                       steps=int(round(t_end / h)))
    return solve


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _robot(exu, ei, sc, mbs, h, t_end, label):
    from exudyn.rigidBodyUtilities import RotationMatrix2EulerParameters

    Z1, GA1, Y2 = ROBOT_Q0[:3]
    R = _rz(GA1)
    r1 = np.array([0.0, 0.0, Z1])
    r2 = r1 + R @ [0.0, Y2, 0.0]
    P = r1 + R @ [0.0, Y2 + ROBOT_L, 0.0]
    r3 = P + R @ [0.0, ROBOT_C, 0.0]
    ep = list(RotationMatrix2EulerParameters(R))
    ground = mbs.AddObject(ei.ObjectGround())
    objs, nodes = [], []
    for r, m, I in zip((r1, r2, r3), ROBOT_MASSES, ROBOT_INERTIAS):
        n = mbs.AddNode(ei.NodeRigidBodyEP(referenceCoordinates=[*r, *ep]))
        o = mbs.AddObject(ei.ObjectRigidBody(mass=m, inertia=[*I, 0.0, 0.0, 0.0], nodeNumber=n))
        objs.append(o)
        nodes.append(n)

    def rigid(body, p):
        return mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=body, localPosition=list(p)))
    c1, c2, c3 = (rigid(o, [0.0, 0.0, 0.0]) for o in objs)
    for c, m in zip((c1, c2, c3), ROBOT_MASSES):
        mbs.AddLoad(ei.Force(markerNumber=c, loadVector=[0.0, 0.0, -m * GRAVITY]))
    # joint frames: marker 0's (the ground's turned to body 1's start orientation Rz(GA1); body 1's; body 2's)
    g0 = mbs.AddMarker(ei.MarkerBodyRigid(bodyNumber=ground, localHT=exu.HT(rotation=R, translation=[0.0, 0.0, 0.0])))
    mbs.AddObject(ei.ObjectJointGeneric(markerNumbers=[g0, c1], constrainedAxes=[1, 1, 0, 1, 1, 0]))
    mbs.AddObject(ei.ObjectJointGeneric(markerNumbers=[c1, c2], constrainedAxes=[1, 0, 1, 1, 0, 1]))
    mbs.AddObject(ei.ObjectJointGeneric(markerNumbers=[rigid(objs[1], [0.0, ROBOT_L, 0.0]),
                                                       rigid(objs[2], [0.0, -ROBOT_C, 0.0])],
                                        constrainedAxes=[1, 1, 1, 0, 1, 1]))
    # the drives: constant loads set per law segment; the time-dependent laws (L1Z in segments 0
    # and 1, F2Y in segment 0) as symbolic user functions (evaluated in C++), one per segment
    f1z = mbs.AddLoad(ei.Force(markerNumber=c1, loadVector=[0.0, 0.0, 0.0]))
    l1z = mbs.AddLoad(ei.Torque(markerNumber=c1, loadVector=[0.0, 0.0, 0.0]))
    f2y_2 = mbs.AddLoad(ei.Force(markerNumber=c2, bodyFixed=True, loadVector=[0.0, 0.0, 0.0]))
    f2y_1 = mbs.AddLoad(ei.Force(markerNumber=c1, bodyFixed=True, loadVector=[0.0, 0.0, 0.0]))
    l3x_3 = mbs.AddLoad(ei.Torque(markerNumber=c3, bodyFixed=True, loadVector=[0.0, 0.0, 0.0]))
    l3x_2 = mbs.AddLoad(ei.Torque(markerNumber=c2, bodyFixed=True, loadVector=[0.0, 0.0, 0.0]))
    from exudyn.advancedUtilities import CreateSymbolicUserFunction

    esym = exu.symbolic
    symbolic = {  # (segment, load) -> symbolic user function
        (0, l1z): lambda mbs_, t, v: [0.0, 0.0, 673.0 * t - 508.0],
        (1, l1z): lambda mbs_, t, v: [0.0, 0.0, 148.0 * esym.exp(-5.5 * (t - 0.5)) + 8.0],
        (0, f2y_2): lambda mbs_, t, v: [0.0, 36.0 * t + 986.0, 0.0],
        (0, f2y_1): lambda mbs_, t, v: [0.0, -(36.0 * t + 986.0), 0.0],
    }
    symbolic = {k: CreateSymbolicUserFunction(mbs, f, "loadVectorUserFunction", k[1]) for k, f in symbolic.items()}

    def set_segment(i: int, t: float) -> None:
        F1Z, L1Z, F2Y, _, L3X = (float(x) for x in robot_laws(t, i))
        for ld, vec in ((f1z, [0.0, 0.0, F1Z]), (l1z, [0.0, 0.0, L1Z]), (f2y_2, [0.0, F2Y, 0.0]),
                        (f2y_1, [0.0, -F2Y, 0.0]), (l3x_3, [L3X, 0.0, 0.0]), (l3x_2, [-L3X, 0.0, 0.0])):
            mbs.SetLoadParameter(ld, "loadVector", vec)
            mbs.SetLoadParameter(ld, "loadVectorUserFunction", symbolic.get((i, ld), 0))
    sens = [(mbs.AddSensor(ei.SensorNode(nodeNumber=n, storeInternal=True, writeToFile=False,
                                         outputVariableType=exu.OutputVariableType.Position)),
             mbs.AddSensor(ei.SensorNode(nodeNumber=n, storeInternal=True, writeToFile=False,
                                         outputVariableType=exu.OutputVariableType.RotationMatrix))) for n in nodes]
    mbs.Assemble()
    init = mbs.systemData.GetSystemState(configuration=exu.ConfigurationType.Initial)
    cuts = [0.0] + [b for b in ROBOT_BREAKS if b < t_end] + [t_end]
    grid = robot_grid(t_end)

    def solve():
        mbs.systemData.SetSystemState(init, configuration=exu.ConfigurationType.Initial)
        pos = [[], [], []]
        rot = [[], [], []]
        for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            set_segment(i, a)
            exu.SolveDynamic(mbs, _settings(exu, h, a, b, 0.05))
            for k, (sp, sr) in enumerate(sens):
                dp, dr = mbs.GetSensorStoredData(sp), mbs.GetSensorStoredData(sr)
                pos[k].append(dp if i == 0 else dp[1:])
                rot[k].append(dr if i == 0 else dr[1:])
            _restart(exu, mbs)
        P_ = [np.vstack(p) for p in pos]
        R_ = [np.vstack(r)[:, 1:].reshape(-1, 3, 3) for r in rot]
        T = P_[0][:, 0]
        k = np.searchsorted(T, grid - 1e-9)
        return PeerRun("exudyn", label, grid, joint_coordinates([p[k, 1:] for p in P_], [r[k] for r in R_]),
                       steps=int(round(t_end / h)))
    return solve


def joint_coordinates(r, R) -> np.ndarray:
    """(Z1, GA1, Y2, BE2, AL3) from the bodies' positions r[i] (n, 3) and rotations R[i] (n, 3, 3)."""
    R1, R2, R3 = R
    Z1 = r[0][:, 2]
    GA1 = np.unwrap(np.arctan2(R1[:, 1, 0], R1[:, 0, 0]))
    Y2 = np.einsum("ij,ij->i", r[1] - r[0], R1[:, :, 1])
    Ry = np.einsum("nji,njk->nik", R1, R2)
    Rx = np.einsum("nji,njk->nik", R2, R3)
    BE2 = np.arctan2(Ry[:, 0, 2], Ry[:, 0, 0])
    AL3 = np.arctan2(Rx[:, 2, 1], Rx[:, 1, 1])
    return np.column_stack([Z1, GA1, Y2, BE2, AL3])
