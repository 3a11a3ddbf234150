"""The command line's argument types (positive numbers, counts) and output checks (a file or a
folder that can be written), shared by cli.py and view/cli.py."""
from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

_WHAT = {"positive": "a finite number > 0", "nonnegative": "a finite number >= 0",
         "fraction": "a number in (0, 1] (a fraction of the critical step)"}


def _number(kind: str):
    """An argparse type: a float that is finite and positive, non-negative or a fraction in (0, 1]
    (argparse turns the refusal into exit code 2 with the option's name)."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        ok = math.isfinite(x) and {"positive": x > 0, "nonnegative": x >= 0, "fraction": 0 < x <= 1}[kind]
        if not ok:
            raise argparse.ArgumentTypeError(f"{text!r}: must be {_WHAT[kind]}")
        return x
    parse.__name__ = kind
    return parse


def _count(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be 1 or more")
    return n

POSITIVE, NONNEGATIVE, FRACTION = _number("positive"), _number("nonnegative"), _number("fraction")

RESULT_SUFFIXES = (".h5", ".hdf5", ".csv")


class BadOutput(Exception):
    """An output place that cannot be written (checked before a run, exit code 2)."""


def _probe(folder: Path, what: str) -> None:
    """Create and remove a temporary file in ``folder``: the one test of writability that also holds
    for root and read-only or virtual file systems."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".twinbody-probe-"):
            pass
    except OSError as e:
        raise BadOutput(f"cannot write {what} in {folder}: {e.strerror or e}; choose another place") from None


def check_output_file(path: Path) -> None:
    """-o before a run: a known format and a folder that exists and can be written."""
    if path.is_dir():
        raise BadOutput(f"-o {path}: is a folder; give a file name ending in .h5 or .csv")
    if path.suffix not in RESULT_SUFFIXES:
        raise BadOutput(f"-o {path}: unknown output format {path.suffix or '(no extension)'!r}: use .h5 (everything, "
                        "streamed while the run goes on) or .csv (columns with units)")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadOutput(f"-o {path}: the folder {folder} does not exist")
    _probe(folder, f"the results file {path.name}")


def check_output_folder(path: Path, what: str) -> None:
    """--out / --cache before a run: not a file, and the nearest existing folder above can be written."""
    if path.exists() and not path.is_dir():
        raise BadOutput(f"{what} {path} exists and is not a folder; choose another")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise BadOutput(f"{what} {path}: {probe} is a file, not a folder")
    _probe(probe, what)
