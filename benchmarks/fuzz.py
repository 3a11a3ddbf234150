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
    stats = []
    for block in re.split(r"\n(?=tests/test_fuzz.py::)", out)[1:]:
        name = block.split("::", 1)[1].split(":", 1)[0]
        sec = sum(float(x) for x in re.findall(r"during \w+ phase \(([\d.]+) seconds\)", block))
        counts = [tuple(map(int, m)) for m in re.findall(r"(\d+) passing, (\d+) failing, and (\d+) invalid", block)]
        if not counts:  # a warning that names the test, not its statistics
            continue
        ok, bad, inv = (sum(c[i] for c in counts) for i in range(3))
        stats.append((name, sec, ok, bad, inv))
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
