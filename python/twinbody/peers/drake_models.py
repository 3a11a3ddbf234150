"""Drake (pip ``drake``) model of the robot: a MultibodyPlant in continuous time (time_step 0),
minimal coordinates. Drake has no cylindrical joint, so each is a PrismaticJoint + RevoluteJoint
with a massless body between them (fine for the articulated-body algorithm: the massless body
always carries massive outboard bodies along its axis). The drives are a C++
SymbolicVectorSystem of t whose numeric parameters are the law segment's coefficients, feeding
the plant's applied-generalized-force port (each coordinate is the displacement along the
actuated axis, so the joint force is the actuator value); the law jumps by stopping with
AdvanceTo at 0.5 and 1.5 s and switching the parameters; outputs by a VectorLogSink every 0.05 s.

Error-controlled RK5 and BS3 lose accuracy after rejected steps in Drake 1.51 (a stale
kinematics cache: RK5 at accuracy 1e-8 gives 2.8e-7 where 2.1e-9 is due): the fixed-step settings
are the ones compared, with error-controlled RK3. A fixed step is cut at every 0.05 s log event,
so h above 0.05 steps at 0.05.
"""
from __future__ import annotations

import numpy as np

from . import (GRAVITY, ROBOT_BREAKS, ROBOT_C, ROBOT_INERTIAS, ROBOT_L, ROBOT_MASSES, ROBOT_Q0, PeerRun, end_time,
               robot_grid)

# (integrator, fixed step h or None, target accuracy or None)
SETTINGS = {"robot": [("RK5", 0.05, None), ("BS3", 0.05, None), ("RK3", None, 1e-6)]}

# F1Z = p0; L1Z = p1 + p2 t + p3 exp(-5.5 (t - 0.5)); F2Y = p4 + p5 t; L3X = p6 (per law segment)
SEGMENT_PARAMETERS = (
    (6348.0, -508.0, 673.0, 0.0, 986.0, 36.0, 63.5),
    (4905.0, 8.0, 0.0, 148.0, -2.0, 0.0, 49.05),
    (3462.0, 240.0, 0.0, 0.0, -1019.0, 0.0, 34.6),
)


def available() -> bool:
    try:
        import pydrake.multibody.plant  # noqa: F401
    except ImportError:
        return False
    return True


def set_integrator(sim, integrator: str, h: float | None, accuracy: float | None):
    """The simulator's integrator (RK5, BS3, RK3) at fixed step h, or error-controlled at accuracy."""
    from pydrake.all import ResetIntegratorFromFlags

    scheme = {"RK5": "runge_kutta5", "BS3": "bogacki_shampine3", "RK3": "runge_kutta3"}[integrator]
    integ = ResetIntegratorFromFlags(sim, scheme, h if h is not None else 0.1)
    if h is not None:
        integ.set_fixed_step_mode(True)
    else:
        integ.set_target_accuracy(accuracy)
    return integ


def build(scene: str, setting, t_end: float | None = None):
    if scene != "robot":
        raise ValueError(f"the Drake peer models the robot only, not {scene!r}")
    from pydrake.all import (DiagramBuilder, FixedOffsetFrame, LogVectorOutput, MultibodyPlant, PrismaticJoint,
                             RevoluteJoint, RigidTransform, RotationalInertia, Simulator,
                             SpatialInertia, SymbolicVectorSystem, Variable)
    from pydrake.symbolic import exp

    integrator, h, accuracy = setting
    t_end = end_time(scene, t_end)
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(time_step=0.0))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])

    def inertia(m, I, com=(0.0, 0.0, 0.0)):
        return SpatialInertia.MakeFromCentralInertia(m, np.array(com), RotationalInertia(*I))

    zero = SpatialInertia.Zero()
    b1z = plant.AddRigidBody("b1z", zero)
    b1 = plant.AddRigidBody("body1", inertia(ROBOT_MASSES[0], ROBOT_INERTIAS[0]))
    b2y = plant.AddRigidBody("b2y", zero)
    b2 = plant.AddRigidBody("body2", inertia(ROBOT_MASSES[1], ROBOT_INERTIAS[1]))
    b3 = plant.AddRigidBody("body3", inertia(ROBOT_MASSES[2], ROBOT_INERTIAS[2], (0.0, ROBOT_C, 0.0)))
    z, y, x = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    joints = [plant.AddJoint(PrismaticJoint("Z1", plant.world_frame(), b1z.body_frame(), z)),
              plant.AddJoint(RevoluteJoint("GA1", b1z.body_frame(), b1.body_frame(), z)),
              plant.AddJoint(PrismaticJoint("Y2", b1.body_frame(), b2y.body_frame(), y)),
              plant.AddJoint(RevoluteJoint("BE2", b2y.body_frame(), b2.body_frame(), y))]
    P = plant.AddFrame(FixedOffsetFrame("P", b2.body_frame(), RigidTransform([0.0, ROBOT_L, 0.0])))
    joints.append(plant.AddJoint(RevoluteJoint("AL3", P, b3.body_frame(), x)))
    plant.Finalize()
    order = [jt.velocity_start() for jt in joints]
    t = Variable("t")
    p = [Variable(f"p{i}") for i in range(7)]
    law = [p[0], p[1] + p[2] * t + p[3] * exp(-5.5 * (t - 0.5)), p[4] + p[5] * t, 0.0 * t, p[6]]
    out = [None] * 5
    for k, i in enumerate(order):
        out[i] = law[k]
    # (one dummy state with zero rate: Drake 1.51's SymbolicVectorSystem fails on an empty dynamics vector)
    s = Variable("s")
    drives = builder.AddSystem(SymbolicVectorSystem(time=t, state=[s], parameter=p, dynamics=[0.0 * s], output=out))
    builder.Connect(drives.get_output_port(0), plant.get_applied_generalized_force_input_port())
    logger = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=0.05)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    integ = set_integrator(sim, integrator, h, accuracy)
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    dctx = drives.GetMyMutableContextFromRoot(ctx)
    label = f"Drake {integrator} " + (f"fixed h {h:g}" if h is not None else f"accuracy {accuracy:g}")
    grid = robot_grid(t_end)
    qi = [jt.position_start() for jt in joints]
    q0 = np.zeros(5)
    q0[qi] = ROBOT_Q0

    def solve():
        ctx.SetTime(0.0)
        plant.SetPositions(pctx, q0)
        plant.SetVelocities(pctx, np.zeros(5))
        logger.FindMutableLog(ctx).Clear()
        dctx.get_mutable_numeric_parameter(0).SetFromVector(SEGMENT_PARAMETERS[0])
        sim.Initialize()
        for seg, tb in enumerate([b for b in ROBOT_BREAKS if b < t_end] + [t_end]):
            sim.AdvanceTo(tb)
            if seg + 1 < len(SEGMENT_PARAMETERS):
                dctx.get_mutable_numeric_parameter(0).SetFromVector(SEGMENT_PARAMETERS[seg + 1])
        log = logger.FindLog(ctx)
        T, X = log.sample_times(), log.data()
        k = np.searchsorted(T, grid - 1e-9)
        q = X[:, np.minimum(k, len(T) - 1)][qi].T
        return PeerRun("drake", label, grid, q, steps=integ.get_num_steps_taken())

    return solve
