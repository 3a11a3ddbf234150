"""A compiled scene keeps its runs' native IDA drivers for the next runs of the same options
(ida.DriverPool), and tb.simulate takes a CompiledScene (tb.compile_scene): what a kept driver
gives must be what a new one gives, bit for bit (the source: the run made with a new system and
driver in the same process, DriverPool.release() first), and the pool must stay bounded."""
from __future__ import annotations

import threading

import numpy as np
import pytest

import twinbody as tb
from twinbody.solvers import ida, ida_backends

TIMING = ("cpu_time", "wall_time", "redundancy_check_cpu")


def same(a: tb.Result, b: tb.Result) -> bool:
    ca, cb = a.columns(), b.columns()
    return ca.keys() == cb.keys() and all(np.array_equal(np.asarray(ca[k]), np.asarray(cb[k])) for k in ca)


def stats(r: tb.Result) -> dict:
    return {k: v for k, v in r.stats.items() if k not in TIMING}


CASES = [  # (scene, options): each linear solver kind, the three formulations, restarts at drive-law jumps
    ("squeezer", dict(t_end=0.2)),  # GGL, eigen-schur (its reduced S by the refactoring sparse LU), a restart
    ("squeezer", dict(t_end=0.2, formulation="index3", energy="warn")),  # index-3: any changed bit grows
    ("squeezer", dict(t_end=0.05, linear_solver="sparse")),
    ("squeezer", dict(t_end=0.05, linear_solver="sundials-dense", formulation="index1")),
    ("squeezer", dict(t_end=0.05, linear_solver="superlumt")),
    ("robot", dict(formulation="index1", rtol=1e-7, energy="off", jacobian="first-order")),
    ("four-bar-chain", dict(t_end=0.3)),  # the sparse passage monitor, a singular passage
]


@pytest.mark.parametrize("name,opts", CASES, ids=[f"{n}-{'-'.join(map(str, o.values()))}" for n, o in CASES])
def test_a_kept_driver_gives_a_new_drivers_results_bit_for_bit(name, opts):
    cs = tb.compile_scene(tb.load_scene(name))
    ida.DriverPool.release()
    with pytest.warns() if opts.get("energy") == "warn" else _nothing():
        fresh = tb.simulate(cs, **opts)
        again = tb.simulate(cs, **opts)  # the kept driver (and system)
        third = tb.simulate(cs, **opts)
    assert ida.DriverPool.count() == 1
    for r in (again, third):
        assert same(fresh, r)
        assert stats(fresh) == stats(r)
    ida.DriverPool.release()


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_the_tuned_driver_and_other_options_are_kept_apart():
    """The key holds every option and module setting a driver is made from: a run at another rtol,
    or with another ida_backends.TUNING, gets its own driver, and each equals its new-driver run."""
    cs = tb.compile_scene(tb.load_scene("robot"))
    opts = dict(formulation="index1", energy="off", t_end=0.6)
    ida.DriverPool.release()
    first = {}
    for rep in range(2):
        for rtol in (1e-6, 1e-8):
            for tuning in ({}, {"init_step": 1e-5, "nonlin_conv_coef": 0.1}):
                ida_backends.TUNING = tuning
                try:
                    r = tb.simulate(cs, rtol=rtol, **opts)
                finally:
                    ida_backends.TUNING = {}
                key = (rtol, tuple(tuning))
                if rep == 0:
                    first[key] = r
                else:
                    assert same(first[key], r) and stats(first[key]) == stats(r), key
    assert ida.DriverPool.count() == 4  # one per option set
    assert stats(first[(1e-6, ())]) != stats(first[(1e-8, ())])
    assert stats(first[(1e-6, ())]) != stats(first[(1e-6, ("init_step", "nonlin_conv_coef"))])
    ida.DriverPool.release()


def test_the_pool_is_bounded_and_released():
    """At most DriverPool.SIZE option sets per compiled scene (the oldest freed: 10 SUNDIALS
    objects each, cpp/src/ida_native.cpp); release() frees them all; a failed run frees its own."""
    live = tb._core.ida_live_objects
    ida.DriverPool.release()
    cs = tb.compile_scene(tb.load_scene("squeezer"))
    base = live()
    for rtol in (1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7):
        tb.simulate(cs, rtol=rtol, t_end=1e-3)
    assert ida.DriverPool.count() == ida.DriverPool.SIZE == 4
    assert live() - base == 10 * ida.DriverPool.SIZE
    nan = tb.load_scene("squeezer-testset")
    nan.torques[0].value = "0.033 + 0*sqrt(0.0002 - t)"  # NaN past 0.2 ms (ida.solve: the law is not checked)
    ncs = tb.compile_scene(nan)
    with pytest.raises(tb.SolverError, match="IDA failed"):
        ida.solve(ncs, rtol=1e-8, t_end=4e-4)
    assert live() - base == 40 and "ida-drivers" not in ncs.memo
    assert ida.DriverPool.release() == 4 and live() == base
    # a run that takes a kept driver and is refused before it integrates frees it (while its
    # exception is still held, as pytest.raises holds it)
    tb.simulate(cs, rtol=1e-6, t_end=1e-3)
    assert live() - base == 10
    with pytest.raises(tb.SolverError, match="output_times must lie in") as refused:
        tb.simulate(cs, rtol=1e-6, t_end=1e-3, output_times=[0.0, 1.0])
    assert live() == base and refused.value is not None and ida.DriverPool.count() == 0
    # nor is a large dense driver kept (its n^2 Jacobian: DriverPool.MAX_N_DENSE)
    chain = tb.compile_scene(tb.load_scene("chain-60"))
    r = tb.simulate(chain, linear_solver="dense", t_end=1e-4)
    assert r.meta["linear_solver"] == "dense" and ida.DriverPool.count() == 0 and live() == base
    assert tb._core.DaeSystem(chain.model, 0, 0.0, 0.0, []).n > ida.DriverPool.MAX_N_DENSE


def test_simulate_takes_a_compiled_scene():
    """tb.simulate(tb.compile_scene(scene)) is tb.simulate(scene) (both paths), and a compiled
    scene is its own copy: editing the Scene afterwards changes what the next compile makes, not it."""
    scene = tb.load_scene("squeezer")
    cs = tb.compile_scene(scene)
    for method, opts in (("mbd", dict(t_end=0.02)), ("fe", dict(t_end=0.002, dt=2e-6))):
        assert same(tb.simulate(scene, method, **opts), tb.simulate(cs, method, **opts))
    assert tb.compile_scene(cs) is cs
    with pytest.raises(TypeError, match="compiled already"):
        tb.compile_scene(cs, startup_ramp=0.1)
    before = tb.simulate(cs, t_end=0.02)
    scene.torques[0].value = 0.05
    assert same(before, tb.simulate(cs, t_end=0.02))
    assert not same(before, tb.simulate(scene, t_end=0.02))


def test_threads_running_one_compiled_scene_take_their_own_drivers():
    """The native driver releases the GIL: two threads running one compiled scene at once each get
    the serial run's results (a kept driver is taken by one run alone)."""
    cs = tb.compile_scene(tb.load_scene("squeezer"))
    ida.DriverPool.release()
    ref = tb.simulate(cs, t_end=0.05, rtol=1e-8)
    out: list = [None] * 4
    errors: list = []

    def work(i):
        try:
            out[i] = tb.simulate(cs, t_end=0.05, rtol=1e-8)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(out))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert all(same(ref, r) and stats(ref) == stats(r) for r in out)
    assert ida.DriverPool.count() == 1
    ida.DriverPool.release()
