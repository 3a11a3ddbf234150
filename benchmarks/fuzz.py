"""The long fuzzing campaign: the properties of tests/test_fuzz.py with many examples each.

    python benchmarks/fuzz.py [EXAMPLES_PER_PROPERTY]   # default 2000; writes benchmarks/fuzz.md

Each property runs in pytest with TWINBODY_FUZZ_EXAMPLES set and a random seed; the report lists
the examples run, the time and the failures (each failure found is fixed and pinned as a regression
test: an @example in tests/test_fuzz.py or a case in tests/test_fuzz_regressions.py)."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    env = dict(os.environ, TWINBODY_FUZZ_EXAMPLES=str(n), TWINBODY_FUZZ_SEED="1")
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(ROOT / "tests/test_fuzz.py"),
                        "--hypothesis-show-statistics", "--hypothesis-seed", str(int(time.time()))],
                       env=env, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    out = p.stdout + p.stderr
    stats = re.findall(r"tests/test_fuzz.py::(\w+)(?:\[.*?\])?:\n\n  - during generate phase \(([\d.]+) seconds\):\n"
                       r"    - Typical runtimes: [^\n]*\n    - (\d+) passing examples, (\d+) failing examples, (\d+) invalid",
                       out)
    lines = [f"# Fuzzing campaign ({n} examples per property)", "", f"wall time {wall:.0f} s, pytest exit {p.returncode}",
             "", "| property | seconds | passing | failing | invalid |", "|---|---:|---:|---:|---:|"]
    total = 0
    for name, sec, ok, bad, inv in stats:
        lines.append(f"| {name} | {float(sec):.1f} | {ok} | {bad} | {inv} |")
        total += int(ok) + int(bad)
    lines += ["", f"examples run: {total}", "", "## pytest summary", "", "```",
              *out.strip().splitlines()[-15:], "```"]
    text = "\n".join(lines) + "\n"
    (ROOT / "benchmarks" / "fuzz.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
