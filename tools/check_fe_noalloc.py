"""Check that the FE path's inner loop does not allocate: count malloc/calloc/realloc calls (a tiny
LD_PRELOAD shim, compiled here with the system C compiler) around ExplicitSystem.advance(n) for two
step counts; the counts must not grow with n.

    python tools/check_fe_noalloc.py [scene] [--dt 4e-6]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SHIM = r"""
#include <stddef.h>
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
static long tb_count = 0;
long tb_alloc_count(void) { return __atomic_load_n(&tb_count, __ATOMIC_RELAXED); }
void *malloc(size_t n) { __atomic_add_fetch(&tb_count, 1, __ATOMIC_RELAXED); return __libc_malloc(n); }
void *calloc(size_t a, size_t b) { __atomic_add_fetch(&tb_count, 1, __ATOMIC_RELAXED); return __libc_calloc(a, b); }
void *realloc(void *p, size_t n) { __atomic_add_fetch(&tb_count, 1, __ATOMIC_RELAXED); return __libc_realloc(p, n); }
"""

CHILD = r"""
import ctypes, sys
import twinbody as tb
from twinbody.solvers import explicit
shim = ctypes.CDLL(None)
count = shim.tb_alloc_count
count.restype = ctypes.c_long
S = explicit._Setup(sys.argv[1], dt=float(sys.argv[2]), kp=None, damping_ratio=0.1, safety=0.9, smoothing=None,
                    equilibrium_start=False)
p, s = S.plan, S.sys
s.set_penalty(p.kp_rows, p.cp_rows, p.offset, False)
s.set_follow(True, p.safety)  # the effective-mass update every 256 steps is in the loop too
s.set_limits(1e300, 1e300, 0.0)
s.reset(0.0, S.q0, S.v0, p.dt)
s.advance(10)
c0 = count()
junk = [bytearray(1 << 20) for _ in range(4)]  # the shim must see these
if count() - c0 < 4:
    sys.exit("the allocation counter does not work (LD_PRELOAD not effective)")
out = []
for n in (1000, 100000):
    c0 = count()
    s.advance(n)
    out.append(count() - c0)
print(*out)
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="squeezer")
    ap.add_argument("--dt", type=float, default=4e-6)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        so = Path(d) / "count_alloc.so"
        src = Path(d) / "count_alloc.c"
        src.write_text(SHIM)
        subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(so), str(src)], check=True)
        env = dict(os.environ, LD_PRELOAD=str(so))
        r = subprocess.run([sys.executable, "-c", CHILD, args.scene, str(args.dt)], env=env, capture_output=True,
                           text=True, check=True)
    small, big = (int(x) for x in r.stdout.split())
    print(f"allocations during advance(1000): {small}, during advance(100000): {big}")
    ok = big <= small
    print("OK: the inner loop does not allocate" if ok else "FAIL: allocations grow with the number of steps")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
