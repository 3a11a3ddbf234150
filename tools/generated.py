"""The end of every tools/derive_*.py: check the committed scene file against what the script
writes (--check, exit 1 if it differs), or write it."""
from __future__ import annotations

from pathlib import Path


def write_or_check(target: Path, text: str, check: bool, script: str, note: str = "") -> int:
    """--check: 0 if ``target`` holds ``text``, else 1 with what to run; otherwise write it. ``note``
    (e.g. the closure gap) is printed with the outcome."""
    tail = f" ({note})" if note else ""
    if check:
        if not target.exists() or target.read_text() != text:
            print(f"{target} differs from what the script writes; run {Path(script).name} without --check")
            return 1
        print(f"{target.name} is up to date{tail}")
        return 0
    target.write_text(text)
    print(f"wrote {target}{tail}")
    return 0
