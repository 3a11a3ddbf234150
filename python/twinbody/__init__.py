"""twinbody: rigid multibody systems solved by constraints + IDA and by penalty joints + explicit stepping."""
from .errors import TwinbodyError, SceneError, ExpressionError, AssemblyError, SolverError  # noqa: F401
