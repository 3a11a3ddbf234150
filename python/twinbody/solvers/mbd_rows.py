"""An MBD run's rows as its RunRecorder keeps them (ida.solve, tb.Simulation): the buffers, the
stored columns read from them, and the integrators' view of them."""
from __future__ import annotations

import numpy as np

from ..model import CompiledScene
from .recorder import input_columns


def row_buffers(L: dict, nv: int) -> dict[str, tuple]:
    """The RunRecorder buffers of an MBD run of layout L: times, y, and of y' the accelerations
    (its velocities' block: the rest of y' is not kept, and would be half an MBD row's bytes, whose
    first touch costs more per output than the interpolation; rec.last("YP") has the last output's
    whole y', through Rows and ida._Stepping)."""
    return {"T": (), "Y": (L["n"],), "A": (nv,)}


def columns(sys, cs: CompiledScene, B: dict, lo: int, hi: int) -> dict:
    """The stored columns (columns.STORED) of buffer rows lo .. hi - 1 of an MBD run."""
    L = sys.layout
    T, Y = B["T"][lo:hi], B["Y"][lo:hi]
    zeros = np.zeros(hi - lo)
    return {"t": T, "q": Y[:, L["iq"]:L["iq"] + sys.nq], "v": Y[:, L["iv"]:L["iv"] + sys.nv],
            "a": B["A"][lo:hi], "multipliers": Y[:, L["il"]:L["il"] + sys.nc],
            "energy/work": Y[:, L["iw"]] if L["iw"] >= 0 else zeros,
            "energy/dissipated": Y[:, L["id"]] if L["id"] >= 0 else zeros, "energy/penalty": zeros,
            **input_columns(cs, B, lo, hi)}


class Rows:
    """A RunRecorder's buffers T, Y and the accelerations (YP: y''s velocities' block) as the
    integrators write them (ida_backends.Outputs): rows 0 .. count - 1; committed to the recorder
    as they come."""

    def __init__(self, rec, iv: int, nv: int):
        self.rec, self.iv, self.nv = rec, iv, nv

    T = property(lambda self: self.rec.buf["T"])
    Y = property(lambda self: self.rec.buf["Y"])
    YP = property(lambda self: self.rec.buf["A"])

    @property
    def count(self) -> int:
        return self.rec.count

    @count.setter
    def count(self, n: int) -> None:
        self.rec.commit(n - self.rec.count)

    def append(self, t, y, yp) -> None:
        if self.rec.room() <= 0:
            self.rec.make_room()
        i = self.rec.count
        self.T[i], self.Y[i], self.YP[i] = t, y, yp[self.iv:self.iv + self.nv]
        self.rec.commit(1)
        self.take_last_yp(np.array(yp, float))

    def take_last_yp(self, yp) -> None:
        """The whole y' of the last row (a singular crossing restarts from it)."""
        self.rec.seed_last({"YP": yp})
