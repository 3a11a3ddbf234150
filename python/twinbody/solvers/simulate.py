"""simulate(): one entry point for both solution paths."""
from __future__ import annotations

import functools
import inspect
import math

import numpy as np

from ..errors import SolverError
from ..model import CompiledScene, compile_scene
from ..scenes.registry import load_scene
from ..scenes.scene import Scene


def simulate(scene: Scene | CompiledScene | str, method: str = "mbd", *, t_end: float | None = None, output_times=None,
             progress=None, **options):
    """Run a scene on the MBD path (``method="mbd"``, options of :func:`twinbody.solvers.ida.solve`:
    rtol, atol, formulation, baumgarte, linear_solver ("auto" (default): dense below
    ``ida.SPARSE_CROSSOVER`` DAE unknowns, sparse above; "dense"; "sparse"), redundant ("remove"
    (default): redundant constraint rows are taken out of the DAE, the Result's
    ``meta["redundant_rows"]`` names them and those joints' reactions are not unique; "error":
    refuse such scenes), singular ("relax" (default): where IDA stalls in a singular configuration
    the stretch is redone at ``ida.SINGULAR_RTOL`` and the run goes on, listed in
    ``stats["singular_passages"]``; every passage, stalled or not, is listed in
    ``stats["singular_configurations"]`` with a SingularPassageWarning; "error": raise at the first), max_order, max_step, max_num_steps (IDA steps between two outputs, default 1e7), output (an .h5 file streamed while the run goes on, twinbody.stream)) or the FE path (``method="fe"``). Returns a
    :class:`twinbody.Result`.

    ``scene``: a Scene, a built-in scene's name or file path, or a CompiledScene
    (``tb.compile_scene(scene)``): compiled once and run many times, as a Drake diagram is built
    once and simulated from many states; a Scene is compiled here (cached by its content, which
    costs a pickle of it per call: model.compile_scene)."""
    if method not in ("mbd", "fe"):
        raise SolverError(f"unknown method {method!r}: use 'mbd' (constraints + IDA) or 'fe' (penalty + explicit)")
    unknown = sorted(set(options) - set(solver_options(method)))
    if unknown:
        import difflib

        near = {u: difflib.get_close_matches(u, solver_options(method), n=1, cutoff=0.75) for u in unknown}
        hints = "".join(f" ('{u}': did you mean {m[0]!r}?)" for u, m in near.items() if m)
        raise SolverError(f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))} for "
                          f"method {method!r}{hints}; its options: {', '.join(solver_options(method))} "
                          "(docs/python-api.md)")
    if isinstance(scene, CompiledScene):
        cs = scene
    else:
        cs = compile_scene(scene if isinstance(scene, Scene) else load_scene(scene))  # cached: a pickle of it
    t_run = cs.scene.t_end if t_end is None else t_end
    if not (isinstance(t_run, (int, float)) and math.isfinite(t_run) and t_run > 0):
        raise SolverError(f"t_end must be a finite number of seconds > 0, got {t_end!r}")
    cs.check_laws(0.0, float(t_run))
    if method == "mbd":
        from . import ida

        return ida.solve(cs, t_end=t_end, output_times=output_times, progress=progress, **options)
    from . import explicit

    return explicit.solve(cs, t_end=t_end, output_times=output_times, progress=progress, **options)


@functools.lru_cache(maxsize=None)
def solver_options(method: str) -> list[str]:
    """The options ``simulate`` takes for a method (from the solvers' signatures)."""
    from . import explicit, ida

    fn = ida.solve if method == "mbd" else explicit.solve
    return [p for p in inspect.signature(fn).parameters if p not in ("cs", "scene", "progress") and not p.startswith("_")]


def open_result(path):
    """The Result in a results file, its columns read when indexed (``Result.open``): also while
    a run writes the file, and after the process writing it was killed."""
    from ..result import Result

    return Result.open(path)


def resume(path, *, keep: str | None = None, progress=None, flush_seconds: float | None = None):
    """Continue the run a results file holds (killed, or stopped by Ctrl-C) from its last chunk
    on disk to the end time it asked for, appending to the same file; returns the whole run's
    Result. The FE path continues bit for bit: the file holds the stepper's whole state at every
    chunk (half-step velocities, penalties that followed the masses, energy integrals), so the
    result equals an uninterrupted run's. The MBD path restarts IDA at the last output's state
    (positions, velocities and energy integrals; accelerations and multipliers solved there, BDF
    from order 1), so the result agrees with an uninterrupted run within the tolerance;
    ``meta["resumed"]`` says where the history restarted. ``keep`` (default: the run's own):
    "memory" or "file" (the Result reads from the file)."""
    import tomllib

    from ..errors import TwinbodyError
    from ..scenes.scene import Scene
    from ..stream import FileStore

    store = FileStore(path)
    meta = store.meta
    status = meta.get("status")
    if status == "ok":
        store.close()
        raise TwinbodyError(f"the run in {path} finished (status 'ok'): there is nothing to resume")
    if status == "failed":
        store.close()
        raise TwinbodyError(f"the run in {path} failed ({meta.get('error', '?')}); resuming it would meet the same "
                            "failure: run it again with other options")
    if status not in ("running", "interrupted") or "options" not in meta or "scene_toml" not in meta:
        store.close()
        raise TwinbodyError(f"{path} is not the file of a streamed run that can be resumed (status {status!r})")
    method = meta["method"]
    opts = {k: v for k, v in meta["options"].items() if k != "keep"}
    keep = keep or meta["options"].get("keep", "memory")
    scene = Scene.from_dict(tomllib.loads(meta["scene_toml"]))
    if store.rows == 0:  # nothing on disk yet: the run again
        store.close()
        return simulate(scene, method, output=path, keep=keep, progress=progress, flush_seconds=flush_seconds,
                        **opts)
    point = _ResumeFE(store) if method == "fe" else _ResumeMBD(store)
    run = dict(opts, output=path, keep="file", progress=progress, flush_seconds=flush_seconds, _resume=point)
    if method == "fe":
        from . import explicit

        res = explicit.solve(scene, **run)
    else:
        from . import ida

        res = ida.solve(compile_scene(scene), **run)
    return res.in_memory() if keep == "memory" else res


class _Resume:
    """Where a resumed run starts: the file's last complete row."""

    def __init__(self, store):
        self.store = store
        n = self.rows = store.rows
        self.time = float(store.columns["t"][n - 1])
        before = store.meta.get("resumed") or []
        self.note = list(before) + [dict(from_row=n, time=self.time, how=self.how)]


class _ResumeFE(_Resume):
    how = "the stepper's whole state restored from the file: bit for bit the uninterrupted run"

    def __init__(self, store):
        from ..errors import TwinbodyError

        super().__init__(store)
        cp = store.checkpoints()
        if cp is None or not len(cp) or cp[-1, 0] != self.rows - 1:
            store.close()
            raise TwinbodyError(f"{store.path} holds no stepper state for its last chunk (a file of an earlier "
                                "version?): the FE run cannot be continued bit for bit; run it again")
        self.state = cp[-1, 1:]

    def skip(self, sys, maxima, first_steps, first_times, rows_iter) -> list:
        """Restore the stepper and the accuracy check's maxima (each with size, restore); the rows
        after the file's: (steps, times, step before) pieces."""
        from ..errors import TwinbodyError

        k = len(sys.snapshot())
        if len(self.state) != k + sum(m.size for m in maxima):
            raise TwinbodyError(f"{self.store.path}: its stepper state holds {len(self.state)} numbers where this "
                                f"version keeps {k + sum(m.size for m in maxima)} (a file of another version?): the FE "
                                "run cannot be continued bit for bit; run it again")
        sys.restore(self.state[:k])
        for m in maxima:
            m.restore(self.state[k:k + m.size])
            k += m.size
        n, done = self.rows, 0
        chunk = (first_steps, first_times)
        while chunk is not None and done + len(chunk[0]) < n:
            done += len(chunk[0])
            chunk = next(rows_iter, None)
        if chunk is None:
            return []
        steps, times = chunk
        i = n - done  # the file's last row is chunk row i - 1
        if times[i - 1] != self.time or int(steps[i - 1]) != sys.steps:
            raise TwinbodyError(f"{self.store.path}: the run's output grid and the file's rows do not match "
                                f"(row {n - 1}: t = {self.time!r} s in the file, {float(times[i - 1])!r} s now)")
        return [(steps[i:], times[i:], int(steps[i - 1]))]


class _ResumeMBD(_Resume):
    how = "IDA restarted at this output's state (BDF history restarted)"

    def __init__(self, store):
        super().__init__(store)
        c, n = store.columns, self.rows
        self.q, self.v = np.asarray(c["q"][n - 1]), np.asarray(c["v"][n - 1])
        self.work, self.dissipated = float(c["energy/work"][n - 1]), float(c["energy/dissipated"][n - 1])

    def energy(self, L) -> np.ndarray:
        """A state vector holding the energy integrals where layout L puts them (ida_backends.pack)."""
        y = np.zeros(L["n"])
        if L["iw"] >= 0:
            y[L["iw"]] = self.work
        if L["id"] >= 0:
            y[L["id"]] = self.dissipated
        return y
