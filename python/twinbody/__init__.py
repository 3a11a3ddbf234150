"""twinbody: rigid multibody systems solved two ways from one scene, and compared.

* MBD path (``method="mbd"``): joints as algebraic constraints with multipliers, SUNDIALS IDA.
* FE path (``method="fe"``): joints as penalty spring-dampers, an explicit central-difference stepper.

    import twinbody as tb
    scene = tb.load_scene("squeezer")
    res = tb.simulate(scene, method="mbd", rtol=1e-8)
"""
import os as _os

# SuperLU_MT (scikit-sundae's sparse solver) opens an OpenMP team on every factorisation: one
# thread is faster here and does not stall when the other core is busy. Must precede the import.
_os.environ.setdefault("OMP_NUM_THREADS", "1")
# The same for OpenBLAS (numpy's small set-up solves): its idle helper threads spin and would be
# counted in the process CPU time of a solve. Effective when twinbody is imported before numpy.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from importlib.metadata import PackageNotFoundError as _PNF, version as _version  # noqa: E402

try:
    __version__ = _version("twinbody")
except _PNF:  # pragma: no cover - running from a source tree without installation
    __version__ = "0+unknown"

from .errors import (TwinbodyError, SceneError, SweepError, ExpressionError, AssemblyError, SolverError,  # noqa: E402,F401
                     TwinbodyWarning, SingularPassageWarning, AccuracyWarning, AssemblyWarning, BackendWarning,
                     ModelImportWarning)
from .scenes.scene import Scene  # noqa: E402,F401
from .scenes.registry import load_scene, builtin_scenes  # noqa: E402,F401
from .result import Result  # noqa: E402,F401
from .model import CompiledScene, compile_scene  # noqa: E402,F401
from .solvers.simulate import open_result, resume, simulate  # noqa: E402,F401
from .solvers.simulation import Simulation  # noqa: E402,F401
from . import sweep  # noqa: E402,F401  (callable: tb.sweep(...) runs a sweep)
from . import importers  # noqa: E402,F401  (tb.importers.load_urdf, load_mjcf: docs/models.md)
