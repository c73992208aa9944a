"""Scale-out timings: sharded sweeps, batch-size cost, study memory, float32 error.

Each measurement runs in its own subprocess (a forced CPU device count must be set before JAX
starts; peak RSS is per process). Run from the repository root:

    python benchmarks/scale_sweep.py devices  [--cases 512]   # cases/s on 1 vs 2 CPU devices
    python benchmarks/scale_sweep.py batch    [--sizes 64,256,1024]  # cost per case vs batch
    python benchmarks/scale_sweep.py memory   [--cases 64,128,256] [--chunk 32]  # peak RSS
    python benchmarks/scale_sweep.py float32                   # summaries f32 vs f64
    python benchmarks/scale_sweep.py all

Every run uses the AGB case with a coarse casing (`--mesh-size-mm`, default 40) and a short
window (`--duration`, `--transient`, default 2 ms each: ~1 mesh period kept) so that a figure
takes minutes on a 2-core CPU; the compile is done before timing (one warm-up call) and
1-device and 2-device runs are interleaved (`--repeats`) so a shared machine's load affects
both alike. With several CPU devices in one process the gearbox groups hold one case each
(`jaxgear.sweep.gearbox_group_size`), so the 1- and 2-device runs do the same work. Results
are printed as one JSON line per figure (and appended to `--log`).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import textwrap
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

_SETUP = textwrap.dedent('''
    import dataclasses, json, resource, sys, time
    import jax
    jax.config.update("jax_enable_x64", {x64})
    import jax.numpy as jnp
    import numpy as np
    import jaxgear as jg
    case = jg.cases.agb()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                mesh_size={mesh_size} * 1e-3))
    model = jg.build(case)
    SIM = dict(duration={duration}, transient={transient})
''')

_DEVICES = textwrap.dedent('''
    n, reps = {cases}, {repeats}
    acc = jnp.linspace(-50.0, 50.0, n)
    g = 1  # several CPU devices in one process: groups of one case (gearbox_group_size)
    def run(d):
        t = time.perf_counter()
        sw = jg.sweep(model, accel_g=acc, devices=d, group_size=g, keep_responses=False, **SIM)
        jax.block_until_ready(sw.summary)
        return time.perf_counter() - t, sw
    t1, a = run(1); t2, b = run(2)  # compile both
    diff = max(float(jnp.max(jnp.abs(a.summary[k] - b.summary[k]) /
                         (jnp.max(jnp.abs(a.summary[k])) + 1e-300))) for k in a.summary)
    times = {{1: [], 2: []}}
    for _ in range(reps):
        for d in (1, 2):
            times[d].append(run(d)[0])
    best = {{d: min(v) for d, v in times.items()}}
    print(json.dumps({{"figure": "devices", "cases": n, "group_size": g,
                      "cases_per_s_1dev": n / best[1], "cases_per_s_2dev": n / best[2],
                      "speedup": best[1] / best[2], "times_s": times,
                      "compile_and_first_run_s": [t1, t2],
                      "max_rel_diff_1dev_vs_2dev": diff}}))
''')

_BATCH = textwrap.dedent('''
    out = []
    for n in {sizes}:
        acc = jnp.linspace(-50.0, 50.0, n)
        t = time.perf_counter()
        sw = jg.sweep(model, accel_g=acc, keep_responses=False, **SIM)
        jax.block_until_ready(sw.summary)
        first = time.perf_counter() - t
        best = float("inf")
        for _ in range({repeats}):
            t = time.perf_counter()
            sw = jg.sweep(model, accel_g=acc, keep_responses=False, **SIM)
            jax.block_until_ready(sw.summary)
            best = min(best, time.perf_counter() - t)
        print(json.dumps({{"figure": "batch", "cases": n, "seconds": best,
                          "ms_per_case": 1e3 * best / n, "compile_and_first_run_s": first}}),
              flush=True)
''')

_MEMORY = textwrap.dedent('''
    from jaxgear.sampling import Uniform
    n, chunk = {cases}, {chunk}
    t = time.perf_counter()
    res = jg.study(model, {{"mesh.te_amplitude1": Uniform(2e-6, 5e-6),
                           "bearing1.k_radial": Uniform(4e8, 6e8)}}, n=n, chunk_size=chunk,
                   store=sys.argv[1], overloads_g=[0.0], metrics=["dte_mean", "bearing1_radial_mean"],
                   **SIM)
    print(json.dumps({{"figure": "memory", "cases": n, "chunk": chunk, "chunks": -(-n // chunk),
                      "seconds": time.perf_counter() - t, "failed": int(res.failed.size),
                      "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
''')

_FLOAT = textwrap.dedent('''
    res = {}
    for a in (-50.0, 0.0, 50.0):
        s = jg.summarize(jg.simulate(model, jg.LevelFlight(a * jg.G0), throw=False, **SIM))
        res[a] = {k: float(v) for k, v in s.items()}
    np.save(sys.argv[1], np.array([json.dumps(res)]))
''')


def _python(script: str, *args, env_extra=None) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("XLA_FLAGS", None)
    env.update(env_extra or {})
    r = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True,
                       text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-3000:])
    return r.stdout


def _emit(line: str, log: pathlib.Path | None) -> None:
    for ln in line.strip().splitlines():
        if ln.startswith("{"):
            print(ln, flush=True)
            if log is not None:
                with open(log, "a") as f:
                    f.write(ln + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["devices", "batch", "memory", "float32", "all"])
    ap.add_argument("--cases", default=None)
    ap.add_argument("--sizes", default="64,256,1024")
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--mesh-size-mm", type=float, default=40.0)
    ap.add_argument("--duration", type=float, default=0.002)
    ap.add_argument("--transient", type=float, default=0.002)
    ap.add_argument("--log", type=pathlib.Path, default=None)
    a = ap.parse_args(argv)
    setup = {"mesh_size": a.mesh_size_mm, "duration": a.duration, "transient": a.transient}
    todo = ["devices", "batch", "memory", "float32"] if a.what == "all" else [a.what]
    stamp = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cpus": os.cpu_count()}
    _emit(json.dumps({"figure": "run", **stamp, **setup}), a.log)
    if "devices" in todo:
        s = _SETUP.format(x64=True, **setup) + _DEVICES.format(cases=int(a.cases or 512),
                                                               repeats=a.repeats)
        _emit(_python(s, env_extra={"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}),
              a.log)
    if "batch" in todo:
        sizes = [int(x) for x in a.sizes.split(",")]
        _emit(_python(_SETUP.format(x64=True, **setup) + _BATCH.format(sizes=sizes,
                                                                       repeats=a.repeats)), a.log)
    if "memory" in todo:
        import tempfile

        for n in [int(x) for x in (a.cases or "64,128,256").split(",")]:
            with tempfile.TemporaryDirectory() as d:
                s = _SETUP.format(x64=True, **setup) + _MEMORY.format(cases=n, chunk=a.chunk)
                _emit(_python(s, str(pathlib.Path(d) / "s.nc")), a.log)
    if "float32" in todo:
        import tempfile

        import numpy as np

        with tempfile.TemporaryDirectory() as d:
            out = {}
            for x64 in (True, False):
                p = str(pathlib.Path(d) / f"{x64}.npy")
                _python(_SETUP.format(x64=x64, **setup) + _FLOAT, p)
                out[x64] = json.loads(str(np.load(p)[0]))
        worst = {}
        for a_ in out[True]:
            for k, v64 in out[True][a_].items():
                v32 = out[False][a_][k]
                scale = max(abs(out[True][b][k]) for b in out[True])
                err = abs(v32 - v64) / scale if scale > 0 else abs(v32 - v64)
                if not np.isfinite(v32):
                    err = float("inf")
                worst[k] = max(worst.get(k, 0.0), err)
        top = sorted(worst.items(), key=lambda kv: -kv[1])
        _emit(json.dumps({"figure": "float32", "overloads_g": [-50, 0, 50],
                          "max_rel_error_over_metrics": top[0][1],
                          "worst_metrics": dict(top[:6]),
                          "median_rel_error": float(np.median(list(worst.values())))}), a.log)


if __name__ == "__main__":
    main()
