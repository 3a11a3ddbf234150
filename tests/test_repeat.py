"""Repeatability: the same scene and options give bit-identical results across runs and across
processes, and the results file records what is needed to repeat the run."""
from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np

import twinbody as tb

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
        assert sorted(a) == sorted(b) and len(a) > 10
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
