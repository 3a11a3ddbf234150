"""Repeatability: the same scene and options give bit-identical results across runs and across
processes, and the results file records what is needed to repeat the run."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

import twinbody as tb
from twinbody.solvers import dof

RUN = ["run", "squeezer", "-q", "--t-end", "0.005"]


def _arrays(path) -> dict:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def test_two_processes_give_identical_bytes(tmp_path):
    for method, extra in (("fe", ["--dt", "1e-6"]), ("mbd", [])):
        files = []
        for k in range(2):
            out = tmp_path / f"{method}{k}.h5"
            subprocess.run([sys.executable, "-m", "twinbody.cli", *RUN, "--method", method, *extra, "-o", str(out)],
                           check=True, capture_output=True)
            files.append(out)
        a, b = _arrays(files[0]), _arrays(files[1])
        # a streamed file holds the stored columns (columns.STORED; derived ones come from them when read)
        assert sorted(a) == sorted(b) and {"t", "q", "v", "a", "multipliers", "energy/work"} <= set(a)
        for k in a:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert a[k].tobytes() == b[k].tobytes(), f"{method}: {k} differs between two processes"
        # and in this process, in memory
        res = tb.simulate("squeezer", method=method, t_end=0.005, **({"dt": 1e-6} if method == "fe" else {}))
        assert res.q.tobytes() == a["q"].tobytes() and res.t.tobytes() == a["t"].tobytes()


def test_metadata_records_how_to_repeat(tmp_path):
    out = tmp_path / "r.h5"
    tb.simulate("squeezer", method="fe", dt=1e-6, t_end=0.001, output=out)
    res = tb.Result.load(out)
    m = res.meta
    assert m["scene_hash"] == tb.load_scene("squeezer").content_hash()
    assert tb.Scene.from_dict(__import__("tomllib").loads(m["scene_toml"])).content_hash() == m["scene_hash"]
    assert m["options"]["dt"] == 1e-6 and m["options"]["t_end"] == 0.001
    p = m["provenance"]
    assert {"numpy", "scipy", "scikit-sundae", "h5py", "twinbody"} <= set(p["versions"])
    assert p["versions"]["numpy"] == np.__version__ and p["python"] and p["machine"] and p["platform"]
    # the recorded scene and options repeat the run bit for bit
    again = tb.simulate(tb.Scene.from_dict(__import__("tomllib").loads(m["scene_toml"])), method="fe",
                        **{k: v for k, v in m["options"].items() if v is not None})
    assert again.q.tobytes() == res.q.tobytes()


# Scenes past every size threshold: chain-200 (600 velocity coordinates) and the four-bar chain
# (243) are above the FE planner's dense limit (penalty.DENSE_MAX_DOFS: the critical step by
# Lanczos) and the MBD path's sparse crossover (ida.SPARSE_CROSSOVER DAE unknowns: SuperLU), and
# the four-bar chain's passage monitor watches a minor of 242 rows (sparse LU above 64).
LARGE = [("chain-200", "fe"), ("chain-200", "mbd"), ("four-bar-chain", "fe"), ("four-bar-chain", "mbd")]
LARGE_SCRIPT = ("import sys; sys.path.insert(0, %r); import numpy as np; from test_repeat import _large_runs; "
                "np.savez(sys.argv[1], **_large_runs())" % str(Path(__file__).resolve().parent))


def _large_runs() -> dict:
    out = {}
    for scene, method in LARGE:
        kw = dict(dt=2e-6) if method == "fe" else {}
        r = tb.simulate(scene, method=method, t_end=5e-4, output_times=np.linspace(0, 5e-4, 6), **kw)
        for k in ("t", "q", "v", "multipliers"):
            out[f"{scene}/{method}/{k}"] = getattr(r, k)
        if method == "fe":
            out[f"{scene}/fe/kp"] = np.array(list(r.stats["kp"].values()))
            out[f"{scene}/fe/critical_dt"] = np.array(r.stats["critical_dt"])
        else:
            out[f"{scene}/mbd/linear_solver"] = np.array(r.meta["linear_solver"])
    for scene in ("chain-200", "four-bar-chain"):  # the redundancy analysis (rank, singular values)
        rep = dof.analyse(scene)
        out[f"{scene}/dof/singular_values"] = np.asarray(rep.singular_values)
        out[f"{scene}/dof/rank"] = np.array(rep.rank)
    return out


def _same_bits(a: dict, b: dict, what: str) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), f"{k} differs {what}"


def test_large_scenes_repeat_bitwise_in_one_process_and_across_processes(tmp_path):
    """Past every size threshold (LARGE above): two runs in this process and two fresh processes
    give the same bits: kp, the critical step, t, q, v, multipliers, and the degree-of-freedom
    analysis (rank and singular values of G). (Before the start vectors of
    the Lanczos planner were fixed, the second run in a process differed: ARPACK's random start.)
    About 8 s (two runs here, two processes in parallel): the sizes past the thresholds are the point."""
    from twinbody.solvers import ida, penalty

    files = [tmp_path / f"p{k}.npz" for k in range(2)]
    procs = [subprocess.Popen([sys.executable, "-c", LARGE_SCRIPT, str(f)]) for f in files]
    first = _large_runs()
    second = _large_runs()
    assert all(p.wait() == 0 for p in procs)
    _same_bits(first, second, "between two runs in one process")
    for f in files:
        with np.load(f) as z:
            _same_bits(first, dict(z), "between this process and a fresh one")
    # the runs are on the large sides of the thresholds
    for scene in ("chain-200", "four-bar-chain"):
        assert first[f"{scene}/fe/q"].shape[1] > penalty.DENSE_MAX_DOFS  # planar: nq = nv
        assert str(first[f"{scene}/mbd/linear_solver"]) == "sparse"
        assert 3 * first[f"{scene}/mbd/q"].shape[1] > ida.SPARSE_CROSSOVER
