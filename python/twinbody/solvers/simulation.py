"""A simulation the user steps: ``sim = tb.Simulation(scene, method=...)``, ``sim.advance(to=t)``,
``sim.step(n)`` (FE), ``sim.state``, ``sim.set_input(name, value)``, ``sim.result()``.

Both paths reuse their solvers' machinery (solvers/explicit.py's set-up and stepper,
solvers/ida.py's consistent start and integrator); every advance() or step() records one output
row in a RunRecorder (twinbody.solvers.recorder: the rows, the file they stream to, the Result), with
the inputs held at each row as a stored column, so that result() is the usual Result of those
rows. Inputs are the drives declared ``value = {input = VALUE}`` in the scene (docs/scene-format.md), held until the next set: on the FE
path from the current step on (F_n is recomputed, the next kick applies it: a zero-order hold from
t_n), on the MBD path a restart of IDA at the current time (a breakpoint: fresh accelerations and
multipliers). docs/python-api.md has the cost of a Python loop against a state law.
"""
from __future__ import annotations

import math

import numpy as np

from .. import _core
from ..errors import SolverError
from ..model import FORMULATIONS, CompiledScene, compile_scene
from .recorder import RunRecorder, stored_shapes
from ..columns import Deriver
from ..scenes.registry import load_scene
from ..scenes.scene import Scene
from .ida_backends import pack

CHUNK = 20000  # FE steps per C++ call between checks for Ctrl-C


class State:
    """The state at the last output of a Simulation, read with the names of the law grammar:
    ``q(joint, k)``, ``qd(joint, k)``, ``x(body)`` .. ``vz(body)``, ``angle(body)``, ``omega(body)``;
    ``t``, the coordinate and velocity vectors ``qvec``, ``vvec``, and ``result`` (a one-row Result:
    body poses, joint reactions, drive values, energies). A planar revolute joint's ``q`` is the
    bodies' angle difference, exactly the number a state law reads there (the law reads the FE
    path's predicted velocities, ``qd`` the reported v_n: docs/python-api.md)."""

    def __init__(self, sim: "Simulation"):
        self._sim = sim
        self.t = sim.t
        self.qvec, self.vvec = (x.copy() for x in sim._qv(-1))
        self._res = None

    @property
    def result(self):
        if self._res is None:
            self._res = self._sim._result(last=True)
        return self._res

    def _joint(self, name: str, k, rate: bool) -> float:
        cs = self._sim.cs
        j = cs.joint_names.index(name) if name in cs.joint_names else None
        if j is None:
            raise SolverError(f"no joint is named {name!r} (joints: {', '.join(map(repr, cs.joint_names))})")
        jt = cs.scene.joints[j]
        if cs.dim == 2 and jt.type == "revolute":  # theta2 - theta1 (state_laws.cpp)
            val = 0.0
            for sign, b in ((-1.0, jt.body1), (1.0, jt.body2)):
                if b == "ground" or cs.body_kinds[cs.body_names.index(b)] == "particle":
                    continue
                iq, _, iv, _ = cs.body_layout[cs.body_names.index(b)]
                x = self.vvec[iv + 2] if rate else self.qvec[iq + 2]
                val = val + x if sign > 0 else val - x
            return float(val)
        view = self.result.joint(name)
        c = view.coordinate_rates if rate else view.coordinates
        return float(c[0, 0 if k is None else k])

    def q(self, joint: str, k: int | None = None) -> float:
        return self._joint(joint, k, False)

    def qd(self, joint: str, k: int | None = None) -> float:
        return self._joint(joint, k, True)

    def _body(self, name: str, velocity: bool, comp: int, planar_angle: bool = False) -> float:
        cs = self._sim.cs
        if name not in cs.body_names:
            raise SolverError(f"no body is named {name!r} (bodies: {', '.join(map(repr, cs.body_names))})")
        b = cs.body_names.index(name)
        if planar_angle != (comp == 2 and cs.dim == 2) or (planar_angle and cs.body_kinds[b] == "particle"):
            raise SolverError(f"body {name!r}: {'angle/omega read a planar rigid body' if planar_angle else 'a 2-D scene has no z'}")
        iq, _, iv, _ = cs.body_layout[b]
        return float(self.vvec[iv + comp] if velocity else self.qvec[iq + comp])

    def x(self, body): return self._body(body, False, 0)  # noqa: E704
    def y(self, body): return self._body(body, False, 1)  # noqa: E704
    def z(self, body): return self._body(body, False, 2)  # noqa: E704
    def vx(self, body): return self._body(body, True, 0)  # noqa: E704
    def vy(self, body): return self._body(body, True, 1)  # noqa: E704
    def vz(self, body): return self._body(body, True, 2)  # noqa: E704
    def angle(self, body): return self._body(body, False, 2, True)  # noqa: E704
    def omega(self, body): return self._body(body, True, 2, True)  # noqa: E704

    def reaction(self, joint: str) -> np.ndarray:
        """The joint's constraint reaction, body1 on body2 at the joint point, world frame (N)."""
        return self.result.joint(joint).force[0]


class Simulation:
    """A run advanced by the caller (module docstring). ``method``: "mbd" or "fe"; ``options``:
    those of ``tb.simulate`` for that path that concern the integration (MBD: rtol, atol,
    formulation, baumgarte, linear_solver, velocity_scale, max_order, max_step, max_num_steps,
    redundant, assembly, backend; FE: dt, kp, damping_ratio, safety, equilibrium_start,
    max_separation, energy_growth, max_dissipation, max_angle, follow_masses, generic, assembly).
    ``output=``: stream the rows to an HDF5 file (.h5) as ``simulate`` does (every row but the
    last as it goes: an input set at the last row's time still changes it; all of them at close())."""

    def __init__(self, scene, method: str = "mbd", *, output=None, flush_seconds: float | None = None, **options):
        if not isinstance(scene, Scene):
            scene = load_scene(scene)
        if method not in ("mbd", "fe"):
            raise SolverError(f"unknown method {method!r}: 'mbd' or 'fe'")
        self.method = method
        self.restarts = 0
        self._interrupted = False
        self._closed = False
        if method == "fe":
            buffers, path_columns, extra, derive = self._init_fe(scene, options)
        else:
            buffers, path_columns, extra, derive = self._init_mbd(scene, options)
        cs = self.cs

        def columns(buf: dict, lo: int, hi: int) -> dict:  # copies: the last row may change, the buffers grow
            return {k: np.array(x) for k, x in path_columns(cs, buf, lo, hi).items()}

        self._rec = RunRecorder(cs, buffers=dict(buffers, inputs=(len(self._held),)), rows=64, columns=columns,
                                shapes=stored_shapes(cs, extra), meta=self._meta, output=output,
                                flush_seconds=flush_seconds, derive=derive)
        self._rec.start()  # the file, before the first row
        if method == "fe":
            self._record_fe(float(self._sys.time))
        else:
            self._record_mbd(0.0, self._y0, self._yp0)

    # ---- set-up
    def _init_fe(self, scene, o):
        from . import explicit

        known = {"dt", "kp", "damping_ratio", "safety", "equilibrium_start", "max_separation", "energy_growth",
                 "max_dissipation", "max_angle", "follow_masses", "generic", "assembly", "critical_method"}
        self._check(o, known)
        S = explicit._Setup(scene, dt=o.get("dt"), kp=o.get("kp"),
                            damping_ratio=o.get("damping_ratio", explicit.DEFAULT_DAMPING_RATIO),
                            safety=o.get("safety", explicit.DEFAULT_SAFETY), smoothing=None,
                            equilibrium_start=o.get("equilibrium_start", False), method=o.get("critical_method"),
                            assembly=o.get("assembly", "raise"))
        self.cs: CompiledScene = S.cs
        self._S, self._sys = S, S.sys
        self._held = np.asarray(self.cs.model.inputs, float)
        self._sep, follow = explicit.configure(
            S, max_separation=o.get("max_separation"),
            energy_growth=o.get("energy_growth", explicit.DEFAULT_ENERGY_GROWTH), max_angle=o.get("max_angle", explicit.MAX_ANGLE),
            max_dissipation=o.get("max_dissipation", explicit.DEFAULT_MAX_DISSIPATION),
            follow_masses=o.get("follow_masses"), generic=o.get("generic", False))
        self._fe_opts = o
        self._meta = dict(method="fe", dt=S.plan.dt, follow_masses=follow, status="running", simulation=True,
                          assembly=S.assembly.as_meta())
        nj = len(self.cs.joint_names)
        return (explicit.row_buffers(self._sys, nj), explicit.columns, {"joint_violation": (nj,)},
                Deriver(model=self.cs.model))

    def _init_mbd(self, scene, o):
        from . import ida, mbd_rows

        known = {"rtol", "atol", "formulation", "baumgarte", "linear_solver", "velocity_scale", "max_order",
                 "max_step", "max_num_steps", "redundant", "assembly", "backend", "jacobian"}
        self._check(o, known)
        from .ida_backends import choose_backend

        self.cs = cs = compile_scene(scene)
        self._held = np.asarray(cs.model.inputs, float)
        form = o.get("formulation", "ggl")
        if form not in FORMULATIONS:
            raise SolverError(f"unknown formulation {form!r}; choose one of {sorted(FORMULATIONS)}")
        baum = tuple(map(float, o.get("baumgarte", (0.0, 0.0))))
        q, v, a, lam, assembled, removed, _, _ = ida.consistent_start(cs, form, baum, 0.0, o.get("assembly", "raise"),
                                                                      o.get("redundant", "remove"))
        self._sys = sys = _core.DaeSystem(cs.model, FORMULATIONS[form], baum[0], baum[1], removed)
        ida.set_jacobian(sys, o.get("jacobian", "exact"))
        rtol = float(o.get("rtol", 1e-6))
        backend = choose_backend(o.get("backend", "native"))
        make, impl = ida.integrator_maker(
            cs, sys, formulation=form, rtol=rtol, atol=o.get("atol"), velocity_scale=o.get("velocity_scale", 1.0),
            backend=backend, linear_solver=o.get("linear_solver", "auto"), max_order=o.get("max_order", 5),
            max_step=o.get("max_step", 0.0), max_num_steps=o.get("max_num_steps", 10 ** 7), t0=0.0,
            t_end=max(float(cs.scene.t_end), 1.0))
        self._solver = make(rtol)
        self._mbd_opts = dict(o, formulation=form, rtol=rtol)
        self._meta = dict(method="mbd", formulation=form, rtol=rtol, backend=backend, linear_solver_impl=impl,
                          status="running", simulation=True, assembly=assembled.as_meta())
        self._y0, self._yp0 = pack(sys, 0.0, q, v, a, lam)
        self._init_ida(0.0, self._y0, self._yp0)
        from .ida_backends import Outputs

        self._one = Outputs(1, sys.layout["n"])
        return (mbd_rows.row_buffers(sys.layout, sys.nv), lambda cs_, B, lo, hi: mbd_rows.columns(sys, cs_, B, lo, hi), None,
                Deriver(system=sys))

    def _init_ida(self, t, y, yp):
        r = self._solver.init(t, y, yp)
        if not r.success:
            raise SolverError(f"IDA could not (re)start at t = {t:g} s: {r.message}", time=t)
        self._sys.start_counter(t)

    @staticmethod
    def _check(o: dict, known: set) -> None:
        bad = sorted(set(o) - known)
        if bad:
            raise SolverError(f"unknown option{'s' if len(bad) > 1 else ''} {', '.join(bad)} for this method; "
                              f"known: {', '.join(sorted(known))}")

    # ---- rows (in the recorder's buffers; row i: buffer row i, keep="memory")
    def _new_row(self) -> int:
        """The buffer row the next output goes to (the buffers grown when full)."""
        if self._rec.room() <= 0:
            self._rec.grow()
        return self._rec.count

    def _commit(self, i: int) -> None:
        """Row i (a new one, or the last one changed) is complete: its inputs."""
        B = self._rec.buf
        B["inputs"][i] = self._held
        if i == self._rec.count:
            self._rec.commit(1)
            rec = self._rec
            if rec.sink is not None and rec.sink.due(rec.rows):
                rec.flush(rec.rows - 1)

    def _record_fe(self, t, i: int | None = None):
        from .explicit import rows_at

        B = self._rec.buf
        i = self._new_row() if i is None else i
        B["t"][i] = t
        self._sys.record_into(*rows_at(B, i))
        self._commit(i)

    def _record_mbd(self, t, y, yp, i: int | None = None):
        B = self._rec.buf
        i = self._new_row() if i is None else i
        iv = self._sys.layout["iv"]
        B["T"][i], B["Y"][i], B["A"][i] = t, y, yp[iv:iv + self._sys.nv]
        self._commit(i)

    def _qv(self, i):
        B = self._rec.buf
        i = i % self._rec.count
        if self.method == "fe":
            return B["q"][i], B["v"][i]
        L = self._sys.layout
        y = B["Y"][i]
        return y[L["iq"]:L["iq"] + self._sys.nq], y[L["iv"]:L["iv"] + self._sys.nv]

    def _stats(self) -> dict:
        if self.method == "fe":
            return dict(steps=int(self._sys.steps))
        return dict(self._sys.counts, reinitializations=self.restarts)

    def _result(self, last: bool = False):
        """The Result of every row (last: of the last row only)."""
        rec = self._rec
        if not last:
            return rec.result(self._stats(), dict(self._meta))
        from .recorder import make_result

        return make_result(self.cs, stats=self._stats(), meta=dict(self._meta, **rec.base_meta), derive=rec.derive,
                           columns=rec.columns(rec.buf, rec.count - 1, rec.count))

    # ---- the user's calls
    @property
    def t(self) -> float:
        return float(self._rec.buf["t" if self.method == "fe" else "T"][self._rec.count - 1])

    @property
    def state(self) -> State:
        return State(self)

    @property
    def inputs(self) -> list[str]:
        return list(self.cs.inputs)

    def step(self, n: int = 1) -> None:
        """FE: n steps of dt, one output row at the end."""
        if self.method != "fe":
            raise SolverError("step(n) advances the FE path's fixed steps; on the MBD path use advance(to=t)")
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise SolverError(f"step(n) takes a number of steps >= 1, got {n!r}")
        self._fe_steps(int(n))

    def advance(self, to: float) -> None:
        """Integrate up to t = to (FE: the nearest step time) and record an output row there."""
        to = float(to)
        if not (math.isfinite(to) and to >= self.t):
            raise SolverError(f"advance(to={to!r}): the target must be finite and not before the current time "
                              f"{self.t:.9g} s", time=self.t)
        if self.method == "fe":
            n = int(np.rint((to - self._S.t0) / self._S.plan.dt)) - int(self._sys.steps)
            if n > 0:
                self._fe_steps(n)
            return
        self._mbd_to(to)

    def set_input(self, name: str, value: float) -> None:
        """Input ``name`` (a drive declared ``value = {input = ...}``) := value, held until the next set."""
        if name not in self.cs.inputs:
            raise SolverError(f"{name!r} is not an input of scene {self.cs.scene.name!r}: inputs are the torques "
                              f"and actuators written value = {{input = VALUE}} "
                              f"({', '.join(map(repr, self.cs.inputs)) or 'this scene has none'})")
        value = float(value)
        if not math.isfinite(value):
            raise SolverError(f"input {name!r}: the value must be finite, got {value!r}", time=self.t)
        k = self.cs.inputs.index(name)
        self._sys.set_input(k, value)
        self._held[k] = value
        last = self._rec.count - 1
        if self.method == "fe":
            if int(self._sys.steps) == 0:  # before the first step: the start itself (v_{-1/2} with this input)
                self._sys.reset(self._S.t0, self._S.q0, self._S.v0, self._S.plan.dt)
                self._record_fe(float(self._sys.time), i=last)
            return  # (after it: the row at t_n keeps the input its a_n was stepped with)
        # MBD: a breakpoint, a restart from the last row with fresh a, lambda
        y1, yp1 = self._sys.restart_vectors(self.t, self._rec.buf["Y"][last])
        self._record_mbd(self.t, y1, yp1, i=last)  # the row at t carries the right limits, as at a jump
        self._init_ida(self.t, y1, yp1)
        self.restarts += 1

    def result(self):
        """The usual Result of the rows recorded so far (one per advance or step, and t0)."""
        res = self._result()
        res.meta["status"] = "interrupted" if self._interrupted else "ok"
        return res

    def close(self) -> None:
        """Finish the streamed file (output=) with every row so far."""
        if not self._closed:
            self._closed = True
            self._rec.close(self.result(), "interrupted" if self._interrupted else "ok")

    # ---- the paths
    def _interrupt(self, path: str):
        from ..stream import RunInterrupted, interrupted_message

        self._interrupted = True
        res = self.result()
        msg = interrupted_message(self.cs.scene.name, path, self.t, self._rec.rows, self._rec.output)
        raise RunInterrupted(msg, time=self.t, partial=res, output=self._rec.output)

    def _fe_steps(self, n: int) -> None:
        from . import explicit
        from .explicit_checks import failure_message
        from ..stream import catch_interrupt

        sys = self._sys
        with catch_interrupt() as stop:
            while n > 0:
                m = min(n, CHUNK)
                if m < n:
                    done = sys.advance(m)
                    ok = done == m and sys.status == 0
                else:
                    i, B = self._new_row(), self._rec.buf
                    ok = sys.run(np.array([m], np.int64), *explicit.rows_at(B, i)) == 1
                    if ok:
                        B["t"][i] = float(sys.time)
                        self._commit(i)
                n -= m
                if not ok:
                    res = self._result()
                    o = self._fe_opts
                    msg = failure_message(self.cs, sys, self._S.plan, res, dt=o.get("dt"), kp=o.get("kp"),
                                          sep=self._sep, max_dissipation=o.get(
                                              "max_dissipation", explicit.DEFAULT_MAX_DISSIPATION),
                                          t_last=self.t, output=self._rec.output)
                    raise SolverError(msg, time=float(sys.time), partial=res)
                if stop.requested:
                    if n > 0:  # record where it stopped
                        self._record_fe(float(sys.time))
                    self._interrupt("FE")

    def _mbd_to(self, to: float) -> None:
        from .singular import DEPTH
        from ..stream import catch_interrupt

        cs, sys = self.cs, self._sys
        jumps = {b for b, j in cs.breakpoints if j}
        stops = [b for b, _ in cs.breakpoints if self.t < b < to] + [to]
        with catch_interrupt() as stop:
            for b in stops:
                if b <= self.t:
                    continue
                self._one.count = 0
                _, status, _, r = self._solver.advance(np.array([b]), 0, 1, b, self._one, False, DEPTH)
                if status < 0:
                    raise SolverError(f"IDA failed at t = {r.t:.6g} s in scene {cs.scene.name!r}: {r.message}",
                                      time=float(r.t), partial=self.result())
                if self._one.count == 1:
                    y, yp = self._one.Y[0].copy(), self._one.YP[0].copy()
                    if b in jumps:  # a jump in a drive law: fresh a, lambda (the right limits), restart BDF
                        y, yp = sys.restart_vectors(b, y)
                        self._init_ida(b, y, yp)
                    if b == to:
                        self._record_mbd(float(self._one.T[0]), y, yp)
                if stop.requested:
                    self._interrupt("MBD")
