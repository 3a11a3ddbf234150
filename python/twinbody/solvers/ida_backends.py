"""The two ways ida.solve() drives SUNDIALS IDA, behind one small interface.

* ``"native"`` (default): :class:`NativeIntegrator`, the C++ driver ``twinbody._core.IdaNative``.
  IDA calls the C++ residual and Jacobian directly and the outputs of a stretch of the output grid
  are interpolated from IDA's history into preallocated arrays in one call without the GIL. The
  SUNDIALS is the one scikit-sundae ships, loaded at run time; where it does not fit (another
  major version, 64-bit indices, MPI) the run falls back to scikit-sundae with a
  :class:`~twinbody.errors.BackendWarning` that says why.
* ``"sksundae"``: :class:`SksundaeIntegrator`, scikit-sundae's ``IDA`` with Python callbacks and
  one ``step()`` per output: the reference path. With the same options and linear solver both give
  bit-identical results and step counts (tests/test_ida_native.py).

Linear solvers (``linear_solver=``): ``"dense"`` is SUNDIALS' dense LU in both backends, except
index-1 and index-3 in the native backend: our reduced dense solve ``"eigen-schur"``
(linsol_eigen.hpp: the kinematic unknowns, which couple only within their body, eliminated exactly
block by block, then an LU of the rest: the robot's 56 unknowns become 32);
``"sparse"`` is our sparse LU ``"eigen-sparse"`` (COLAMD ordering, pivots and patterns found once,
then one numeric refactorization per Jacobian) in the native backend and SuperLU_MT
(``"superlumt"``) in scikit-sundae's; by name also ``"sundials-dense"``, ``"superlumt"`` (both
backends), ``"eigen-dense"`` (Eigen's partial-pivoting LU, native) and ``"eigen-schur"`` (native;
on GGL, whose kinematic rows couple the bodies, it is a plain LU).
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from .. import _core

BACKENDS = ("native", "sksundae")
LINEAR_SOLVERS = ("auto", "dense", "sparse", "sundials-dense", "superlumt", "eigen-dense", "eigen-sparse", "eigen-schur")
# The solver each backend runs for linear_solver="dense" / "sparse" (benchmarks/native_ida.py):
# SUNDIALS' dense LU (our Eigen dense LU is no faster at these sizes) and, for "sparse", our
# refactorizing sparse LU ("eigen-sparse", linsol_eigen.hpp) in the native backend, SuperLU_MT in
# scikit-sundae's. Ours is faster than both from about 100 unknowns (chain-20, 200 unknowns: 141 ms
# against SuperLU_MT's 193 and the dense LU's 280; chain-100: 986 against 1190). It was held back
# because on the 81-link four-bar chain at rtol 1e-8 its rounding made IDA fail shortly past a
# singular passage; such failures are now crossed at ida.SINGULAR_RTOL when the monitor has seen a
# passage (ida.NEAR_CUT), and the four-bar chain's tests (tests/test_hard_mbd.py: the physical
# branch at rtol 1e-7 and 1e-8 against the oracle, the crossings said) pass with it.
_IMPL = {"native": {"dense": "sundials-dense", "sparse": "eigen-sparse"},
         "sksundae": {"dense": "sundials-dense", "sparse": "superlumt"}}
_NATIVE_KIND = {"sundials-dense": 0, "superlumt": 1, "eigen-dense": 2, "eigen-sparse": 3, "eigen-schur": 4}
STRUCTURE = {"eigen-dense": "dense", "sundials-dense": "dense", "eigen-sparse": "sparse", "superlumt": "sparse",
             "eigen-schur": "dense"}

# A native advance() returns to Python after this much wall time at the latest (Ctrl-C, progress,
# streaming are served between calls).
BUDGET_SECONDS = 0.05

DONE, CANDIDATE, BUDGET = 0, 1, 2  # advance() statuses (< 0: IDA's failure flag)

# benchmarks/native_ida.py sets this: native runs time their residual, Jacobian, linear solver and
# outputs, and the Result's stats get "ida_profile" (seconds and call counts)
PROFILE = False

# The outputs' interpolation in one pass over the unknowns (cpp/src/ida_lincomb.cpp: the bits of
# IDA's own; off: IDA's scale and axpys, for the comparison in tests/test_ida_native.py)
ONE_PASS_OUTPUTS = True

# benchmarks/ida_options.py sets this: IDA settings that users do not touch, passed to every native
# integrator made (keys of NativeIntegrator: dcj, eta_fixed, nonlin_conv_coef, eta_max, startup_dcj, init_step: the first
# step at every start, a number or "estimate", first_step)
TUNING: dict = {}


# Native "dense" on index 1 and index 3: the reduced solve. Measured (callgrind, the native driver's
# IDASolve, instructions per run, against SUNDIALS' dense LU, same build): robot index-1 rtol 1e-10
# 64.4 M -> 51.2 M (set-ups 107 k -> 68 k instructions each, solves 17.1 k -> 13.2 k); squeezer
# test set index-1 rtol 3e-9: 50 k per step (its S sparse; 58 k with a dense S, ~66 k with
# SUNDIALS' LU at rtol 1e-9); CPU of a whole call
# 0.87-0.985 x (benchmarks/peers.md). On GGL it has nothing to eliminate and its plain LU is
# slower than SUNDIALS' (robot rtol 1e-10: 104.5 M against 100.0 M).
REDUCED_DENSE_FORMULATIONS = ("index1", "index3")


def implementation(backend: str, structure_or_name: str, formulation: str = "ggl") -> str:
    """The linear solver a backend runs for linear_solver='dense'/'sparse' or an explicit name."""
    if backend == "native" and structure_or_name == "dense" and formulation in REDUCED_DENSE_FORMULATIONS:
        return "eigen-schur"
    name = _IMPL[backend].get(structure_or_name, structure_or_name)
    if backend == "sksundae" and name.startswith("eigen"):
        from ..errors import SolverError

        raise SolverError(f"linear_solver={structure_or_name!r} is the native backend's: use backend='native'")
    return name


@dataclass
class StepResult:
    """What one IDA call left (the fields of scikit-sundae's IDAResult that ida.py reads)."""
    success: bool
    status: int
    message: str
    t: float
    y: np.ndarray
    yp: np.ndarray


class Outputs:
    """The run's outputs, preallocated: rows 0 .. count-1 of T, Y, YP are final."""

    def __init__(self, rows: int, n: int):
        self.T = np.empty(rows)
        self.Y = np.empty((rows, n))
        self.YP = np.empty((rows, n))
        self.count = 0

    def append(self, t, y, yp) -> None:
        i = self.count
        self.T[i], self.Y[i], self.YP[i] = t, y, yp
        self.count = i + 1

    def views(self, upto: int | None = None):
        n = self.count if upto is None else upto
        return self.T[:n], self.Y[:n], self.YP[:n]


_NATIVE_PROBLEM: list = []  # [reason] once the native driver was found not to fit this install


def native_problem() -> str:
    """'' when the native driver can load scikit-sundae's SUNDIALS here, else why not."""
    if not _NATIVE_PROBLEM:
        try:
            import importlib.util
            import os

            spec = importlib.util.find_spec("sksundae")
            libdir = os.path.join(os.path.dirname(os.path.dirname(spec.origin)), "scikit_sundae.libs") if spec else ""
            import sksundae.ida  # noqa: F401  (maps the libraries: the driver uses that copy)

            _core.sundials_info(libdir)
            _NATIVE_PROBLEM.append("")
        except (RuntimeError, ImportError, OSError) as e:
            _NATIVE_PROBLEM.append(str(e) or type(e).__name__)
    return _NATIVE_PROBLEM[0]


def choose_backend(backend: str) -> str:
    if backend not in BACKENDS:
        from ..errors import SolverError

        raise SolverError(f"unknown backend {backend!r}; choose 'native' (IDA driven from C++, the default) or "
                          "'sksundae' (through scikit-sundae's Python interface)")
    if backend == "native":
        why = native_problem()
        if why:
            from ..errors import BackendWarning

            warnings.warn(f"the native IDA driver cannot use the SUNDIALS installed with scikit-sundae ({why}); "
                          "running through scikit-sundae instead (backend='sksundae': same results, slower)",
                          BackendWarning, stacklevel=4)
            return "sksundae"
    return backend


def first_step(sys, t0, y0, yp0, rtol, atol, init_step) -> float:
    """IDA's first step at a start or restart: ``init_step`` (0: IDA's own estimate, 0.5 /
    |y'|_wrms, which at tight tolerances starts near 1e-10 s and then takes ~20 doublings; > 0: that
    step), or with ``"estimate"`` (TUNING, benchmarks/ida_options.py) the step at which the order-1
    local error h^2 y'' is half the error test's bound (``_core.ida_initial_step``; y'' from a
    backward-Euler correction). Measured (benchmarks/native_ida.md, "The first step"): on the
    robot it cuts steps 10-25 % and Jacobians 30-40 % at a given rtol, but the error at that rtol
    grows about as much (IDA's tiny first steps make the transients after each restart far more
    accurate than the tolerance asks), so the CPU at a given error is unchanged within the noise;
    hence not the default."""
    if init_step == "estimate":
        return _core.ida_initial_step(sys, float(t0), y0, yp0, float(rtol), atol)
    return float(init_step)


class NativeIntegrator:
    """IDA driven from C++ (twinbody._core.IdaNative)."""

    def __init__(self, sys, *, rtol, atol, impl, max_order, max_num_steps, max_step, min_step,
                 algebraic=None, dcj=-1.0, eta_fixed=(-1.0, -1.0), nonlin_conv_coef=-1.0, eta_max=-1.0,
                 startup_dcj=-1.0, init_step=0.0):
        self.sys = sys
        n = sys.n
        ident = np.ones(n)
        if algebraic is not None:
            ident[np.asarray(algebraic, int)] = 0.0
        self._rtol, self._atol, self._init_step = float(rtol), np.asarray(atol, float), init_step
        self._ida = _core.IdaNative(sys, self._rtol, self._atol, ident, algebraic is not None,
                                    int(max_order), int(max_num_steps), float(max_step), float(min_step),
                                    _NATIVE_KIND[impl], float(dcj), float(eta_fixed[0]), float(eta_fixed[1]),
                                    float(nonlin_conv_coef), float(eta_max), float(startup_dcj), PROFILE,
                                    one_pass_outputs=ONE_PASS_OUTPUTS)
        self._scratch = None  # step()'s one-row outputs, made when first used (a singular crossing)

    @property
    def alive(self) -> bool:
        """Whether its SUNDIALS objects are still there (not close()d)."""
        return self._ida is not None

    def begin_run(self) -> None:
        """Another run on this driver (driver_pool.DriverPool): the next init() starts as a new driver's
        first one (IdaNative::begin_run: stats and profile from zero)."""
        self._ida.begin_run()

    def init(self, t0, y0, yp0) -> StepResult:
        h0 = first_step(self.sys, t0, y0, yp0, self._rtol, self._atol, self._init_step)
        flag = self._ida.init(float(t0), y0, yp0, h0)
        return StepResult(flag >= 0, flag, self._ida.message or "IDA (re)initialized", float(t0), y0, yp0)

    def restart(self, t, y_last) -> StepResult:
        """IDA restarted at a breakpoint t where a drive law jumps, from the (q, v) and the energy
        integrals of y_last (IdaNative::restart: DaeSystem::restart_vectors, in C++)."""
        h0 = -1.0 if self._init_step == "estimate" else float(self._init_step)
        flag = self._ida.restart(float(t), y_last, h0)
        return StepResult(flag >= 0, flag, self._ida.message or "IDA restarted", float(t), None, None)

    def _failure(self, status: int, t: float) -> StepResult:
        y, yp = self._ida.state()
        return StepResult(False, status, self._ida.message or f"IDA returned flag {status}", t, y, yp)

    def advance(self, grid, k: int, kend: int, tstop: float, out: Outputs, monitor: bool, depth: float):
        """Outputs grid[k:kend] into out; (next k, status, monitor code, failure StepResult or None)."""
        row = out.count
        k1, status, code, t = self._ida.advance(grid, k, kend, float(tstop), out.T, out.Y, out.YP, row,
                                                bool(monitor), float(depth), BUDGET_SECONDS)
        out.count = row + (k1 - k)
        if k1 > k and out.YP.shape[1] != self.sys.n:  # rows of accelerations: the last whole y' apart
            out.take_last_yp(self._ida.last_yp())
        return k1, status, code, (self._failure(status, t) if status < 0 else None)

    def step(self, tout: float, tstop: float) -> StepResult:
        """One output at tout, not recorded (scikit-sundae's step(tout, tstop=...))."""
        if self._scratch is None:
            self._scratch, self._one = Outputs(1, self.sys.n), np.empty(1)
        self._one[0] = tout
        s = self._scratch
        s.count = 0
        while True:
            k, status, _, t = self._ida.advance(self._one, 0, 1, float(tstop), s.T, s.Y, s.YP, 0, False, 0.0,
                                                math.inf)
            if status < 0:
                return self._failure(status, t)
            if k == 1:
                return StepResult(True, 0, "", float(s.T[0]), s.Y[0].copy(), s.YP[0].copy())

    def stats(self) -> dict:
        if self._ida is None:
            return self._final
        out = self._ida.stats()
        if PROFILE:
            out["ida_profile"] = self._ida.profile()
        return out

    def close(self) -> None:
        """Free the SUNDIALS objects now (the driver was its only holder); stats() still answers.
        An exception's traceback keeps the solve's frame, and with it this object, alive as long as
        the exception is kept (pytest.raises, a sweep's list of failures): without close() the IDA
        memory and the Jacobian would live that long too."""
        if self._ida is not None:
            self._final = self.stats()
            self._ida = None


class SksundaeIntegrator:
    """IDA through scikit-sundae (one Python step() per output)."""

    def __init__(self, sys, *, rtol, atol, impl, max_order, max_num_steps, max_step, min_step, algebraic=None,
                 dcj=-1.0, eta_fixed=(-1.0, -1.0)):
        import sksundae

        if algebraic is not None or dcj >= 0 or max(eta_fixed) >= 0:
            from ..errors import SolverError

            raise SolverError("backend='sksundae' has no suppress-alg error test, Jacobian set-up or step-bound "
                              "options: use backend='native'")
        self.sys = sys

        def resfn(t, y, yp, res):
            sys.residual(t, y, yp, res)

        opts = dict(rtol=rtol, atol=atol, max_order=max_order, max_num_steps=int(max_num_steps),
                    max_step=max_step if max_step > 0 else math.inf,
                    min_step=min_step)
        if STRUCTURE[impl] == "dense":
            def jacfn(t, y, yp, res, cj, JJ):
                sys.jacobian(t, y, yp, cj, JJ)
            opts.update(linsolver="dense", jacfn=jacfn)
        else:
            import scipy.sparse as sp

            colptr, rowind = sys.sparsity()
            pattern = sp.csc_matrix((np.ones(len(rowind)), rowind, colptr), shape=(sys.n, sys.n))

            def jacfn(t, y, yp, res, cj, JJ):
                sys.jacobian_sparse(t, y, yp, cj, JJ)
            opts.update(linsolver="sparse", jacfn=jacfn, sparsity=pattern)
        with warnings.catch_warnings():  # "custom sparse Jacobian approximation ignored": we give jacfn
            warnings.filterwarnings("ignore", message="Custom sparse Jacobian")
            self._ida = sksundae.ida.IDA(resfn, **opts)

    def init(self, t0, y0, yp0) -> StepResult:
        r = self._ida.init_step(t0, y0, yp0)
        return StepResult(bool(r.success), int(r.status), r.message, float(r.t), r.y, r.yp)

    def restart(self, t, y_last) -> StepResult:
        """NativeIntegrator.restart's vectors (DaeSystem.restart_vectors), through scikit-sundae."""
        return self.init(t, *self.sys.restart_vectors(t, y_last))

    def step(self, tout: float, tstop: float) -> StepResult:
        r = self._ida.step(float(tout), tstop=tstop)
        return StepResult(bool(r.success), int(r.status), r.message, float(r.t), r.y, r.yp)

    def advance(self, grid, k: int, kend: int, tstop: float, out: Outputs, monitor: bool, depth: float):
        iq = self.sys.layout["iq"]
        t_start = time.perf_counter()
        while k < kend:
            r = self.step(float(grid[k]), tstop)
            if not r.success:
                return k, r.status, 0, r
            out.append(r.t, r.y, r.yp)
            k += 1
            if monitor:
                code = self.sys.minor_push(r.t, r.y, iq, depth)
                if code:
                    return k, CANDIDATE, code, None
            if time.perf_counter() - t_start > BUDGET_SECONDS:
                return k, BUDGET, 0, None
        return k, DONE, 0, None

    def stats(self) -> dict:
        return {}

    def close(self) -> None:
        """Free scikit-sundae's solver now (NativeIntegrator.close)."""
        self._ida = None


def make_integrator(backend: str, sys, **options):
    if backend == "native":
        return NativeIntegrator(sys, **{**TUNING, **options})
    return SksundaeIntegrator(sys, **options)


def pack(sys, t, q, v, a, lam, energy=None):
    """The DAE vectors y, y' of system sys at state (q, v), accelerations a and multipliers lam at
    time t; ``energy`` (a y): the work and dissipation integrals carried across a restart
    (DaeSystem::pack, the one the native restarts use)."""
    return sys.pack(t, q, v, a, lam, energy)
