"""Singular passages on the MBD path: the monitor that sees the run pass a configuration where the
constraint Jacobian G loses rank, whatever the formulation and the output spacing.

Where IDA stalls at such a configuration, ida.solve() crosses it at a looser rtol (ida.SINGULAR_RTOL)
and lists it in ``stats["singular_passages"]``. A formulation that does not stall there (index-1
at loose tolerances steps straight over the N-four-bar chain's flat position) may come out on
another branch of the motion with nothing to show for it. The monitor makes every passage visible:

* At the start it picks a square minor of G (the active rows, and as many velocity coordinates:
  the pivot columns of a QR with column pivoting, the best-conditioned coordinate partition).
* At every output it evaluates the minor's determinant (C++ MinorSign, sparse LU: sign and
  log-magnitude), or certifies it by a bound against the last one factorized; the native driver
  skips the outputs inside one IDA step between two certified ones (``DEFER``; near a passage the
  bound fails and every output is evaluated). Where G loses rank by m, every maximal minor
  vanishes like |s - s*|^m along the path: the sign changes between two outputs (m odd), or
  log|det| dips at an output (m even, as the four-bar chain's flat position, m = N = 40) by far
  more than it moves between outputs elsewhere. A candidate is a sign change, or an output whose
  log|det| is the least of it and its two neighbours and at least ``DEPTH`` (natural log units)
  below one of them.
* A candidate is confirmed where G itself is singular, not only the chosen partition: log|det| is
  minimized along the chord through the outputs around it (golden section), and there G's
  smallest singular value must be below ``CUT`` of the largest. Otherwise the partition is
  re-chosen at the newest output.

Passages are listed in ``stats["singular_configurations"]`` (estimated time, and the two output
times around it); ``singular="error"`` raises a SolverError at the first one; otherwise one
:class:`SingularPassageWarning` per run says how many there were and where, and that the branch
after a passage is not guaranteed (GGL at the requested tolerance keeps the physical branch of the
four-bar chain in the tests; index-1 may not).
"""
from __future__ import annotations

import numpy as np

from ..errors import SingularPassageWarning  # noqa: F401  (raised by ida.solve with message())
from .dof import DENSE_LIMIT

CUT = 1e-2     # singular where the smallest singular value of G is below this x the largest (at the chord point)
DEPTH = 4.6    # a dip of log|det| by this much (a factor 100) below a neighbouring output is a candidate
GOLDEN = 30    # golden-section steps along the chord
BOUNDED = True  # certify outputs by the bound of MinorSign::push (minor.hpp) instead of factorizing each
# the native driver defers the outputs inside one IDA step after a certified one (MinorSign::push):
# a dense output grid costs about an evaluation per step where the minor is far from singular
DEFER = True


class PassageMonitor:
    """Watches a maximal minor of G along a run (module docstring)."""

    def __init__(self, sys, q0: np.ndarray, dense_limit: int, memo: dict | None = None):
        """``memo`` (a CompiledScene's): keeps the initial partition, a QR of G at q0, for the next
        run from the same start."""
        removed = set(getattr(sys, "removed_rows", []))
        self.rows = [r for r in range(sys.nc) if r not in removed]
        self.sys = sys
        self.active = 0 < len(self.rows) <= dense_limit and len(self.rows) <= sys.nv
        self.passages: list[tuple[float, float, float]] = []
        self.candidates = 0
        self._counts = [0, 0, 0]  # outputs evaluated exactly / certified by the bound / deferred, of minors replaced
        if self.active:
            q0 = np.asarray(q0, float)
            key = ("minor-partition", tuple(self.rows), q0.tobytes())
            cols = memo.get(key) if memo is not None else None
            if cols is None:
                cols = self._partition(q0)
                if memo is not None:
                    memo[key] = cols
            self.active = self._start(cols, q0, 0.0)

    def _partition(self, q) -> list[int] | bool:
        """The best-conditioned coordinate partition at q (the pivot columns of a QR of G with column
        pivoting), or False where there is nothing to watch from (G not finite, or singular here)."""
        import scipy.linalg as sl

        G = self.sys.constraint_jacobian(q)[self.rows]
        if not np.all(np.isfinite(G)):
            return False
        _, R, P = sl.qr(G, pivoting=True, mode="economic")
        d = np.abs(np.diag(R))
        if not len(d) or d[-1] <= 1e-12 * d[0]:  # singular already here: nothing to watch from
            return False
        return sorted(int(c) for c in P[:len(self.rows)])

    def _start(self, cols, q, t) -> bool:
        """Watch the minor of these columns; the history restarts at (t, q)."""
        if cols is False:
            return False
        self._counts = list(self.evaluations())
        self.sys.set_minor(self.rows, cols, BOUNDED, DEFER)
        return self.sys.minor_restart(t, q) != 0  # the sign of the minor at q

    def _choose(self, q, t) -> bool:
        """A new partition (the best-conditioned at q); the history restarts at (t, q)."""
        return self._start(self._partition(q), q, t)

    def evaluations(self) -> tuple[int, int, int]:
        """(outputs whose minor was factorized, outputs certified by the bound, outputs deferred and
        skipped: inside an IDA step between two certified ones) so far."""
        return tuple(c + n for c, n in zip(self._counts, self.sys.minor_counts()))

    def _logdet(self, q) -> float:
        return self.sys.minor(np.ascontiguousarray(q, dtype=float))[1]

    def check(self, t1: float, y: np.ndarray, offset: int = 0) -> float | None:
        """After the output at t1 (q1 = y[offset:offset + nq]): the estimated time of a singular
        configuration passed since the output before it (or at it), or None. The per-output test
        runs in C++ (MinorSign::push); only candidates come back here."""
        if not self.active:
            return None
        code = self.sys.minor_push(t1, y, offset, DEPTH)
        return self.confirm(code, t1) if code else None

    def confirm(self, code: int, t1: float) -> float | None:
        """The per-output test (C++) flagged the output at t1 (code 1: a sign change, 2: a dip):
        the estimated time of the singular configuration, or None if G is regular there."""
        h = self.sys.minor_history()  # (t, q, sign, log|det|), oldest first
        pts = h[-2:] if code == 1 else h
        q1 = np.array(h[-1][1])
        self.candidates += 1
        f, qs = self._minimize(pts)
        G = self.sys.constraint_jacobian(qs)[self.rows]
        s = np.linalg.svd(G, compute_uv=False)
        singular = len(s) > 0 and bool(np.all(np.isfinite(s))) and s[-1] < CUT * s[0]
        if not singular or code == 1:  # a new partition after a sign change or a partition singularity
            self.active = self._choose(q1, t1)
        else:
            self.sys.minor_restart(t1, q1)  # the next candidate needs new outputs
        if not singular:
            return None
        ts = [p[0] for p in pts]
        t = float(np.interp(f, np.linspace(0.0, 1.0, len(ts)), ts))
        self.passages.append((t, ts[0], ts[-1]))
        return t

    def _minimize(self, pts):
        """The point of least log|det| along the piecewise-linear chord through pts (parameter
        f in [0, 1]): golden section (a dip is unimodal there)."""
        qs = [p[1] for p in pts]
        m = len(qs) - 1

        def at(f):
            x = min(max(f, 0.0), 1.0) * m
            i = min(int(x), m - 1)
            return qs[i] + (x - i) * (qs[i + 1] - qs[i])

        g = (np.sqrt(5.0) - 1.0) / 2.0
        a, b = 0.0, 1.0
        c, d = b - g * (b - a), a + g * (b - a)
        fc, fd = self._logdet(at(c)), self._logdet(at(d))
        for _ in range(GOLDEN):
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                fc = self._logdet(at(c))
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                fd = self._logdet(at(d))
        f = 0.5 * (a + b)
        return f, at(f)

    def message(self, scene: str, formulation: str, relaxed: list | None = None) -> str:
        """The warning's text; ``relaxed``: the stretches ida.solve crossed at a looser rtol
        (stats["singular_passages"]: stall time, resume time, rtol)."""
        ts = ", ".join(f"{t:.4g}" for t, _, _ in self.passages[:5]) + (", ..." if len(self.passages) > 5 else "")
        loose = ""
        if relaxed:
            loose = (f" {len(relaxed)} stretch(es) near them, where IDA failed at the requested rtol, were integrated at "
                     f"rtol {relaxed[0][2]:g} (stats['singular_passages']): there the result has that accuracy.")
        return (f"scene {scene!r}: the run passed {len(self.passages)} singular configuration(s) of the constraint "
                f"Jacobian (G loses rank; the mobility jumps there) at t = {ts} s (formulation {formulation!r}). "
                "The branch of the motion after a passage is not guaranteed: check the result, e.g. against the "
                "GGL formulation at a tighter rtol or the FE path; stats['singular_configurations'] lists them, "
                "singular='error' stops at the first one." + loose)


def diagnosis(sys, q: np.ndarray, cut: float = 1e-3) -> str:
    """'' unless q is (close to) a singular configuration: G has singular values below ``cut`` x
    the largest beyond the rows the DAE removed; then a sentence that says how many."""
    try:
        G = sys.constraint_jacobian(np.asarray(q, float))
        if not np.all(np.isfinite(G)) or G.shape[0] > DENSE_LIMIT:
            return ""
        s = np.linalg.svd(G, compute_uv=False)
        if not len(s):
            return ""
        # ranks at a looser cut: near (not only at) the singular point
        rank_here = int(np.sum(s > cut * s[0]))
        generic = G.shape[0] - len(getattr(sys, "removed_rows", []))
        if rank_here < generic:
            return (f"the constraint Jacobian has {generic - rank_here} singular values below {cut:g} of the largest "
                    f"({s[rank_here]:.2g} of {s[0]:.3g}), so the mobility jumps from {sys.nv - generic} to about "
                    f"{sys.nv - rank_here}")
    except Exception:  # a diagnosis must never hide the original failure
        return ""
    return ""
