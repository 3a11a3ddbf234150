"""The package's own error types. Every failure a user can provoke is one of these."""
from __future__ import annotations


def _restore(cls, args, state):
    e = cls.__new__(cls)
    Exception.__init__(e, *args)
    e.__dict__.update(state)
    return e


class TwinbodyError(Exception):
    """Base class of every error twinbody raises on purpose. Errors pickle with their attributes
    (``time``, ``partial``, ``key_path``, ...), so they cross process pools and Dask intact."""

    def __reduce__(self):
        return _restore, (type(self), self.args, dict(self.__dict__))


class SceneError(TwinbodyError, ValueError):
    """A scene file or a scene built in Python is malformed or inconsistent.

    The message names the file (when there is one), the key path of the offending field, the value
    found and what is allowed.
    """

    def __init__(self, message: str, *, path: str | None = None, file: str | None = None):
        self.key_path = path
        self.file = file
        where = ""
        if file:
            where += f"{file}: "
        if path:
            where += f"{path}: "
        super().__init__(where + message)


class SweepError(SceneError):
    """A sweep file (or a sweep built in Python) is malformed: the message names the key path in the
    sweep file (``grid."body.K9.mass"``), the value found and what is allowed."""


class ExpressionError(SceneError):
    """A time-law expression does not parse or uses an unknown name."""


class AssemblyError(TwinbodyError):
    """The initial configuration cannot be brought onto the constraints, or assembling it would
    move the bodies by more than ``solvers.assembly.RAISE_SHARE`` of the scene's size (then
    ``.report`` is the :class:`~twinbody.solvers.assembly.AssemblyReport`)."""


class SolverError(TwinbodyError, RuntimeError):
    """A solver could not meet its tolerance or went unstable.

    ``partial`` holds the Result computed up to the failure (or None).
    """

    def __init__(self, message: str, *, time: float | None = None, partial=None):
        self.time = time
        self.partial = partial
        super().__init__(message)


class TwinbodyWarning(UserWarning):
    """Base of twinbody's own warnings (the CLI prints them as one "warning:" line)."""


class SingularPassageWarning(TwinbodyWarning):
    """An MBD run passed one or more singular configurations of the constraint Jacobian (the
    mobility jumps there and the branch after it is not guaranteed); the Result's
    ``stats["singular_configurations"]`` lists them (twinbody.solvers.singular)."""


class AccuracyWarning(TwinbodyWarning):
    """A run's a-posteriori check (the MBD path's energy balance, ``stats["energy_balance_error"]``;
    the FE path's joint deflections and penalty energy, ``stats["max_deflection_ratio"]``,
    ``stats["penalty_energy_share"]``) found more error than its tolerance suggests, but not so much
    that the run raises."""


class AssemblyWarning(TwinbodyWarning):
    """Assembling the initial state moved a body's points by more than
    ``solvers.assembly.WARN_SHARE`` of the scene's size (or changed the given velocities by that
    share); ``Result.meta["assembly"]`` lists every body moved."""


class BackendWarning(TwinbodyWarning):
    """The MBD path's native IDA driver cannot use the SUNDIALS installed with scikit-sundae (the
    message says why) and the run goes through scikit-sundae instead: same results, slower."""


class ModelImportWarning(TwinbodyWarning):
    """A model imported from URDF or MJCF (twinbody.importers) has elements twinbody does not model
    (joint limits, damping, geometry, ...): one warning per import lists them all."""
