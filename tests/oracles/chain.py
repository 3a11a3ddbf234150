"""chain-N has no closed-form solution: its reference is the MBD path at rtol 1e-10 (GGL), at the
output times of the run it checks. Used by tests/test_hard_fe.py and benchmarks/hard_cases.py to
compare the two paths' accuracy before comparing their costs."""
from __future__ import annotations

import numpy as np

import twinbody as tb

FE_KP = 1e9  # N/m, every joint of every chain-N on the FE path (a physical joint stiffness, the same for all N;
# dt = 0.9 x the critical step): at N = 10 it gives the FE path about the accuracy of MBD at rtol 1e-6
# (errors(10, FE_KP): 2.1e-6 m against 2.9e-6 m, measured)


def link_positions(res, n: int) -> np.ndarray:
    """Centres of the links L0..L(n-1), shape (outputs, n, 2) (m)."""
    return np.stack([res.body(f"L{i}").position for i in range(n)], axis=1)


def errors(n: int, kp: float, *, rtol: float = 1e-6, t_end: float = 1.0, outputs: int = 101):
    """Largest link-centre position error (m) of the FE path with ``kp`` (N/m, every joint; dt = 0.9 x
    critical) and of the MBD path at ``rtol``, against MBD at rtol 1e-10, all at the FE run's output
    times (step times, so that no interpolation enters); and the FE Result."""
    fe = tb.simulate(f"chain-{n}", method="fe", kp=kp, t_end=t_end, output_times=np.linspace(0.0, t_end, outputs))
    ref = tb.simulate(f"chain-{n}", rtol=1e-10, output_times=fe.t, t_end=fe.t[-1])
    mbd = tb.simulate(f"chain-{n}", rtol=rtol, output_times=fe.t, t_end=fe.t[-1])
    P = link_positions(ref, n)
    return np.abs(link_positions(fe, n) - P).max(), np.abs(link_positions(mbd, n) - P).max(), fe
