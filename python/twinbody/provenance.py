"""What a results file records so that a run can be repeated: package and dependency versions,
Python, the machine (the scene text, its hash and the solver options are in the Result's meta)."""
from __future__ import annotations

import functools
import platform
import sys

_DEPENDENCIES = ("numpy", "scipy", "scikit-sundae", "h5py", "rich")


@functools.lru_cache(maxsize=1)
def _cached() -> dict:
    from importlib import metadata

    versions = {}
    for name in ("twinbody",) + _DEPENDENCIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    try:
        from . import _core

        build = dict(_core.build_info)
    except ImportError:  # pragma: no cover - the package always has its core
        build = None
    return dict(versions=versions, build=build, python=sys.version.split()[0], implementation=platform.python_implementation(),
                platform=platform.platform(), machine=platform.machine(), processor=platform.processor(),
                node=platform.node())


def provenance() -> dict:
    """A fresh copy of the provenance record (versions, Python, machine)."""
    c = _cached()
    return dict(c, versions=dict(c["versions"]), build=dict(c["build"] or {}))
