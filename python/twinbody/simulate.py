"""simulate(): one entry point for both solution paths."""
from __future__ import annotations

import functools
import inspect
import math

from .errors import SolverError
from .model import compile_scene
from .scene import Scene, load_scene


def simulate(scene: Scene | str, method: str = "mbd", *, t_end: float | None = None, output_times=None,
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
    :class:`twinbody.Result`."""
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
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t_run = scene.t_end if t_end is None else t_end
    if not (isinstance(t_run, (int, float)) and math.isfinite(t_run) and t_run > 0):
        raise SolverError(f"t_end must be a finite number of seconds > 0, got {t_end!r}")
    cs = compile_scene(scene)  # cached: the same scene again costs a pickle (model.compile_scene)
    cs.check_laws(0.0, float(t_run))
    if method == "mbd":
        from .solvers import ida

        return ida.solve(cs, t_end=t_end, output_times=output_times, progress=progress, **options)
    from .solvers import explicit

    return explicit.solve(scene, t_end=t_end, output_times=output_times, progress=progress, **options)


@functools.lru_cache(maxsize=None)
def solver_options(method: str) -> list[str]:
    """The options ``simulate`` takes for a method (from the solvers' signatures)."""
    from .solvers import explicit, ida

    fn = ida.solve if method == "mbd" else explicit.solve
    return [p for p in inspect.signature(fn).parameters if p not in ("cs", "scene", "progress")]
