"""Vectorised sweeps (docs/api/index.md): a vmapped sweep equals separate simulations.

With a fixed step size the batched and the unbatched programs take the same steps, so they
agree to accumulated round-off: ~300 steps of a lightly damped oscillator, each rounding the
batched and the unbatched matrix products differently, give differences of ~1e-8 of a signal's
peak (measured); the test allows 1e-7. With the adaptive default they agree only to
the solver tolerance: rounding differences between the batched and unbatched matrix products
can flip a step acceptance, after which the trajectories differ at the tolerance level.
"""


import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.study import open_study

SIM = {"duration": 0.005, "transient": 0.005, "sample_rate": 25600.0,
           "stepsize_controller": dfx.ConstantStepSize()}
ACCEL_G = (-5.0, 0.0, 5.0)


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]  # 40 mm casing, built once per session (conftest.py)


@pytest.mark.slow  # a sweep and three separate simulations (~40 s)
def test_sweep_equals_separate_simulations(model):
    sw = jg.sweep(model, accel_g=jnp.array(ACCEL_G), **SIM)
    np.testing.assert_array_equal(np.asarray(sw.overload_g), ACCEL_G)
    assert set(sw.summary) == set(jg.SUMMARY_NAMES)
    # the labelled dataset carries the model's case text, as results.nc from the CLI does
    assert sw.to_xarray().attrs["case_toml"] == jg.casefile.case_to_toml(model.case)
    for i, a in enumerate(ACCEL_G):
        res = jg.simulate(model, jg.LevelFlight(a * jg.G0), **SIM)
        one = jax.tree_util.tree_map(lambda x, i=i: x[i], sw.responses)
        for name in ("q", "qdot", "bearing_loads", "accel_measurement"):
            np.testing.assert_allclose(np.asarray(getattr(one, name)), np.asarray(getattr(res, name)),
                                       rtol=0, atol=1e-7 * float(jnp.max(jnp.abs(getattr(res, name)))))
        summ = jg.summarize(res)
        for k in jg.SUMMARY_NAMES:
            np.testing.assert_allclose(float(sw.summary[k][i]), float(summ[k]), rtol=1e-6,
                                       atol=1e-12, err_msg=k)


def test_sweep_argument_errors(model):
    with pytest.raises(ValueError, match="exactly one of accel_g or maneuvers"):
        jg.sweep(model)


# ------------------------------------------------------------------ groups, devices, hosts
#
# Multi-device runs need XLA_FLAGS before jax starts, so they run in subprocesses. The cheap
# tests shard a small batched ODE (the structure of `jaxgear.solve.simulate_batch`: one
# adaptive step sequence per group, the error norm over the group's cases, so a case's result
# depends on the group it is in); the slow test shards the gearbox sweep itself.

import json
import os
import pathlib
import socket
import subprocess
import sys
import textwrap

ROOT = pathlib.Path(__file__).resolve().parents[1]

_TOY = textwrap.dedent('''
    import jax
    jax.config.update("jax_enable_x64", True)
    import diffrax as dfx
    import jax.numpy as jnp
    import numpy as np
    from jaxgear.sweep import sharded_map

    def toy(shared, group):
        w = shared["w"]
        k, x0 = group["k"], group["x0"]
        sol = dfx.diffeqsolve(
            dfx.ODETerm(lambda t, y, a: -k * y + jnp.sin(w * t) * (1 + k * y**2)), dfx.Tsit5(),
            0.0, 3.0, 0.1, x0, saveat=dfx.SaveAt(t1=True),
            stepsize_controller=dfx.PIDController(rtol=1e-4, atol=1e-6), max_steps=4096)
        return {"y": sol.ys[-1], "steps": jnp.full(k.shape, sol.stats["num_steps"])}

    n = 13
    batch = {"k": jnp.linspace(0.5, 40.0, n)[::-1], "x0": jnp.cos(jnp.arange(n))}
    shared = {"w": jnp.asarray(3.0)}
''')


def _run(script: str, env_extra: dict, tmp_path, name="script.py", args=()) -> subprocess.CompletedProcess:
    p = tmp_path / name
    p.write_text(script)
    env = {**os.environ, **env_extra,
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(p), *args], env=env, capture_output=True,
                          text=True, timeout=600, cwd=tmp_path, check=False)


def test_sharded_groups_equal_single_device_groups(tmp_path):
    script = _TOY + textwrap.dedent('''
        assert len(jax.devices()) == 4
        one = sharded_map(toy, batch, shared=shared, group_size=3, sort_key=batch["k"])
        four = sharded_map(toy, batch, shared=shared, devices=4, group_size=3, sort_key=batch["k"])
        two = sharded_map(toy, batch, shared=shared, devices=jax.devices()[:2], group_size=3,
                          sort_key=batch["k"])
        other = sharded_map(toy, batch, shared=shared, group_size=5, sort_key=batch["k"])
        np.savez("out.npz", one=one["y"], four=four["y"], two=two["y"], other=other["y"],
                 steps=one["steps"], k=np.asarray(batch["k"]))
        try:
            sharded_map(toy, batch, shared=shared, devices=5)
        except ValueError as e:
            print("ERR", e)
        # an optimistix Newton root find (as the static equilibrium's) inside shard_map, with
        # jaxgear's lineax LU (lineax's own fails there): equal to the unsharded lineax.LU
        import lineax as lx, optimistix as optx
        from jaxgear._linsolve import ShardableLU

        def newton(shared, group, lin=ShardableLU()):
            def res(q, args):
                K, f = args
                return K @ q + 1e3 * q**3 - f
            def one(f):
                sol = optx.root_find(res, optx.Newton(rtol=1e-12, atol=1e-12, linear_solver=lin),
                                     jnp.zeros(3), args=(shared["K"], f), throw=False,
                                     adjoint=optx.ImplicitAdjoint(linear_solver=lin))
                return sol.value, sol.result._value
            q, code = jax.vmap(one)(group["f"])
            return {"q": q, "code": code}

        K = jnp.array([[4.0, -1.0, 0.0], [-1.0, 3.0, -1.0], [0.0, -1.0, 2.0]])
        fs = {"f": jnp.outer(jnp.linspace(-2.0, 3.0, 7), jnp.array([1.0, 0.5, -0.2]))}
        sh = sharded_map(newton, fs, shared={"K": K}, devices=4, group_size=2)
        ref = newton({"K": K}, fs, lin=lx.LU())
        np.savez("newton.npz", q=sh["q"], code=sh["code"], ref=np.asarray(ref["q"]),
                 res=np.asarray(jax.vmap(lambda q, f: K @ q + 1e3 * q**3 - f)(sh["q"], fs["f"])))
        from jaxgear.sweep import gearbox_group_size
        assert gearbox_group_size(2, None) == 1 and gearbox_group_size(1, 7) == 7
        try:
            gearbox_group_size(2, 4)
        except ValueError as e:
            print("ERR", e)
    ''')
    r = _run(script, {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}, tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    d = np.load(tmp_path / "out.npz")
    np.testing.assert_allclose(d["four"], d["one"], rtol=1e-13, atol=0)
    np.testing.assert_allclose(d["two"], d["one"], rtol=1e-13, atol=0)
    # the grouping matters (shared step sequences), so the equality above checks the layout:
    # another group size moves the results at the solver tolerance
    assert np.max(np.abs(d["other"] - d["one"])) > 1e-9
    # groups follow the sort key: stiffer (faster) cases share groups and need more steps
    order = np.argsort(d["k"])
    steps = d["steps"][order]
    assert steps[0] < steps[-1]
    assert ("ERR devices=5: only 4 device(s) exist (cpu); on a CPU, force more with "
            "XLA_FLAGS=--xla_force_host_platform_device_count=N") in r.stdout
    z = np.load(tmp_path / "newton.npz")
    assert np.all(z["code"] == 0)
    # the same LU calls; only differently batched products round differently
    np.testing.assert_allclose(z["q"], z["ref"], rtol=1e-13, atol=1e-15)
    assert np.max(np.abs(z["res"])) < 1e-10 and np.max(np.abs(z["q"])) > 0.05
    # several CPU devices in one process: gearbox groups of one case (batched LAPACK limit)
    assert "ERR group_size=4: with 2 CPU devices in one process" in r.stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_STUDY = textwrap.dedent('''
    import json
    from jaxgear.sampling import Normal, Uniform
    from jaxgear.study import FunctionModel, open_study, study

    def lin(v, og):
        y = 3.0 * v["a"] - v["b"] + 0.1 * og * v["a"] ** 2
        return {"y": y, "z": jnp.where(v["a"] > 0.9, jnp.nan, y * og), "s": jnp.arange(4.0) * y}

    LIN = FunctionModel(lin, parameters=("a", "b"), metrics=("y", "z"), spectra=("s",),
                        frequencies=(0.0, 1.0, 2.0, 3.0), name="lin")
    KW = dict(n=45, chunk_size=10, overloads_g=[-1.0, 2.0], spectra=["s"], seed=7)
    DISTS = {"a": Uniform(0.0, 1.0), "b": Normal(0.0, 2.0)}
''')


def test_two_process_distributed_run_equals_single_process(tmp_path):
    """Two local processes (`jax.distributed`, one CPU device each) against one process.

    A batched ODE sharded across both processes' devices (`sharded_map`, gathered on every
    process); and a chunked study (`jaxgear.study`) whose chunks are dealt to the processes,
    gathered and written by process 0: a fresh store, and the resume of a store interrupted
    after its first chunk by a single-process run, each equal (every variable and attribute)
    to the single-process store; a store of another study is refused on both processes.
    """
    host = textwrap.dedent('''
        import sys
        import jax
        pid, port = int(sys.argv[1]), sys.argv[2]
        if pid >= 0:  # before any computation: each process is one host with one CPU device
            jax.config.update("jax_cpu_collectives_implementation", "gloo")
            jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}",
                                       num_processes=2, process_id=pid)
    ''') + _TOY + _STUDY + textwrap.dedent('''
        if pid >= 0:
            assert jax.process_count() == 2 and len(jax.devices()) == 2
        out = sharded_map(toy, batch, shared=shared, devices=jax.devices(), group_size=4,
                          sort_key=batch["k"])
        if pid <= 0:  # gathered on process 0 (every process holds the full result)
            np.save(f"y{pid}.npy", out["y"])
        if pid < 0:  # the single-process reference, and a store interrupted after chunk 1
            study(LIN, DISTS, store="single.nc", **KW)
            def stop(info):
                raise KeyboardInterrupt
            try:
                study(LIN, DISTS, store="part.nc", progress=stop, **KW)
            except KeyboardInterrupt:
                pass
        else:
            seen = []
            res = study(LIN, DISTS, store="multi.nc", progress=lambda i: seen.append(i["chunk"]),
                        **KW)
            assert (res is None) == (pid == 1)
            resumed = []
            study(LIN, DISTS, store="part.nc", progress=lambda i: resumed.append(i["chunk"]), **KW)
            try:
                study(LIN, DISTS, store="multi.nc", **dict(KW, seed=8))
            except ValueError as e:
                print("ERR", e)
            if pid == 0:
                json.dump({"seen": seen, "resumed": resumed}, open("chunks.json", "w"))
            jax.distributed.shutdown()
    ''')
    script = tmp_path / "host.py"
    script.write_text(host)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("XLA_FLAGS", None)
    port = str(_free_port())
    # the same work on one process with two devices (the same groups on each device) first
    single = subprocess.run([sys.executable, str(script), "-1", port], cwd=tmp_path, timeout=600,
                            env={**env, "XLA_FLAGS": "--xla_force_host_platform_device_count=2"},
                            capture_output=True, text=True, check=False)
    assert single.returncode == 0, single.stderr[-3000:]
    import h5netcdf

    with h5netcdf.File(tmp_path / "part.nc", "r") as f:
        assert list(np.asarray(f.variables["chunk_done"][...])) == [1, 0, 0, 0, 0]
    procs = [subprocess.Popen([sys.executable, str(script), str(i), port], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    np.testing.assert_allclose(np.load(tmp_path / "y0.npy"), np.load(tmp_path / "y-1.npy"),
                               rtol=1e-13, atol=0)
    # the study: 5 chunks over 2 processes (3 rounds), written by process 0 in chunk order;
    # the resume computes the 4 missing chunks only
    chunks = json.loads((tmp_path / "chunks.json").read_text())
    assert chunks == {"seen": [1, 2, 3, 4, 5], "resumed": [2, 3, 4, 5]}
    for name in ("multi.nc", "part.nc"):
        _assert_same_store(tmp_path / "single.nc", tmp_path / name)
    assert open_study(tmp_path / "single.nc").failed.size > 0  # failures recorded alike
    for out, _ in outs:  # both processes refuse another study's store (checked on process 0)
        assert "ERR study: store 'multi.nc' belongs to a different study" in out


def _assert_same_store(p, q):
    import h5netcdf

    with h5netcdf.File(p, "r") as f, h5netcdf.File(q, "r") as g:
        assert dict(f.attrs) == dict(g.attrs)
        assert set(f.variables) == set(g.variables)
        for k in f.variables:
            np.testing.assert_array_equal(np.asarray(f.variables[k][...]),
                                          np.asarray(g.variables[k][...]), err_msg=k)


def test_sweep_device_errors(model):
    with pytest.raises(ValueError, match=r"devices=3: only 1 device\(s\) exist"):
        jg.sweep(model, accel_g=jnp.array(ACCEL_G), devices=3, **SIM)
    with pytest.raises(ValueError, match=r"group_size=0: must be an integer >= 1"):
        jg.sweep(model, accel_g=jnp.array(ACCEL_G), group_size=0, **SIM)


@pytest.mark.slow  # compiles the coarse gearbox sweep six ways (~4 min)
def test_sharded_gearbox_sweep_equals_unsharded(tmp_path):
    """The gearbox sweeps on 2 forced CPU devices (`jax.shard_map`, the static equilibrium's
    Newton solves inside it) equal the single-device sweeps."""
    script = textwrap.dedent('''
        import dataclasses
        import jax
        jax.config.update("jax_enable_x64", True)
        import diffrax as dfx
        import jax.numpy as jnp
        import numpy as np
        import jaxgear as jg
        case = jg.cases.agb_linear()
        case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
        model = jg.build(case)
        sim = dict(duration=0.0015, transient=0.0015, sample_rate=25600.0)
        acc = jnp.array([-20.0, 5.0, 0.0, 30.0, -5.0])
        # 2 CPU devices in one process: groups of one case (jaxgear.sweep.gearbox_group_size)
        a = jg.sweep(model, accel_g=acc, devices=1, group_size=1, keep_responses=False, **sim)
        b = jg.sweep(model, accel_g=acc, devices=2, keep_responses=False, **sim)
        fixed = dict(sim, stepsize_controller=dfx.ConstantStepSize())
        c = jg.sweep(model, accel_g=acc, devices=2, keep_responses=False, **fixed)
        d = jg.sweep(model, accel_g=acc, keep_responses=False, **fixed)
        k0 = model.bearings[0].k
        ks = jnp.stack([k0 * f for f in (0.8, 1.0, 1.3)])
        where = lambda m: m.bearings[0].k
        e = jg.sweep_parameter(model, where, ks, jg.LevelFlight(10 * jg.G0), **sim)
        f = jg.sweep_parameter(model, where, ks, jg.LevelFlight(10 * jg.G0), devices=2, **sim)
        np.savez("sw.npz", **{f"e_{k}": v for k, v in e.summary.items()},
                 **{f"f_{k}": v for k, v in f.summary.items()}, **{f"a_{k}": v for k, v in a.summary.items()},
                 **{f"b_{k}": v for k, v in b.summary.items()},
                 **{f"c_{k}": v for k, v in c.summary.items()},
                 **{f"d_{k}": v for k, v in d.summary.items()})
    ''')
    p = tmp_path / "sw.py"
    p.write_text(script)
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, str(p)], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=1800, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    z = np.load(tmp_path / "sw.npz")
    for k in jg.SUMMARY_NAMES:
        scale = np.max(np.abs(z[f"a_{k}"])) + 1e-300
        # same groups on 1 or 2 devices: equal to rounding amplified by the adaptive steps
        # (two separately compiled programs round differently and a step-size decision can
        # move: measured 5.3e-10 and 1.2e-9 here, 5.0e-9 in the 512-case benchmark of
        # benchmarks/README.md, of a metric's largest value; the fixed-step check below has
        # no step decisions)
        np.testing.assert_allclose(z[f"b_{k}"], z[f"a_{k}"], rtol=0, atol=1e-8 * scale, err_msg=k)
        # fixed step: independent of the grouping, so sharded == one batch to the accumulated
        # round-off of differently batched products (1e-7, as for the sweep test above)
        scale = np.max(np.abs(z[f"d_{k}"])) + 1e-300
        np.testing.assert_allclose(z[f"c_{k}"], z[f"d_{k}"], rtol=0, atol=1e-7 * scale, err_msg=k)
        # parameter sweeps: every case has its own step sequence, so any grouping agrees
        scale = np.max(np.abs(z[f"e_{k}"])) + 1e-300
        np.testing.assert_allclose(z[f"f_{k}"], z[f"e_{k}"], rtol=0, atol=1e-7 * scale, err_msg=k)
