"""Scale-out timings: sharded sweeps, processes, batch-size cost, study memory, float32 error.

Each measurement runs in its own subprocess (a forced CPU device count must be set before JAX
starts; peak RSS is per process). Run from the repository root:

    python benchmarks/scale_sweep.py all        # every figure, then the Markdown table
    python benchmarks/scale_sweep.py all --quick  # tiny sizes: checks that it all runs
    python benchmarks/scale_sweep.py devices    [--cases 512]  # cases/s, 1 vs 2 CPU devices
    python benchmarks/scale_sweep.py processes  [--cases 512 --group 64]  # 1 vs 2 processes
    python benchmarks/scale_sweep.py batch      [--sizes 64,256,1024]  # cost per case vs batch
    python benchmarks/scale_sweep.py memory     [--memory-cases 128,10000 --chunk 64]  # peak RSS
    python benchmarks/scale_sweep.py float32    # summaries f32 vs f64

Every run uses the AGB case with a coarse casing (`--mesh-size-mm`, default 40) and a short
window (`--duration`, `--transient`, default 2 ms each: ~1 mesh period kept) so that a figure
takes minutes on a 2-core CPU; the compile is done before timing (one warm-up call) and the
runs compared are interleaved (`--repeats`, default 4, best of) so a shared machine's load affects both
alike. With several CPU devices in one process the gearbox groups hold one case each
(`jaxgear.sweep.gearbox_group_size`), so the 1- and 2-device runs do the same work; the
`processes` figure runs two `jax.distributed` processes of one device each (any group size,
`--group` cases per group) against process 0 alone with the same groups. Results are printed
as one JSON line per figure (and appended to `--log`), then as a Markdown table (`--table`
writes it to a file too).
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
    if len(sys.argv) > 2 and sys.argv[1] == "--process":  # one of two jax.distributed processes
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(coordinator_address="127.0.0.1:" + sys.argv[3],
                                   num_processes=2, process_id=int(sys.argv[2]))
    jax.config.update("jax_enable_x64", True)  # jaxgear.build needs float64
    import jax.numpy as jnp
    import numpy as np
    import jaxgear as jg
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                mesh_size={mesh_size} * 1e-3))
    model = jg.build(case)
    if not {x64}:  # the float32 figure: switch JAX to float32 and cast the built model
        from jaxgear.study import as_float32
        model = as_float32(model)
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

_PROCESSES = textwrap.dedent('''
    # two jax.distributed processes, one CPU device each (run with argv: pid, port); every
    # repeat times the sweep split over both processes, then process 0 alone (process 1 waits
    # at a barrier, so its core is free), interleaved
    from jax.experimental import multihost_utils
    n, reps, g = {cases}, {repeats}, {group}
    acc = jnp.linspace(-50.0, 50.0, n)
    me = [jax.local_devices()[0]]
    def run(devs):
        t = time.perf_counter()
        sw = jg.sweep(model, accel_g=acc, devices=devs, group_size=g, keep_responses=False, **SIM)
        jax.block_until_ready(sw.summary)
        return time.perf_counter() - t, sw
    def alone():
        out = run(me) if jax.process_index() == 0 else (0.0, None)
        multihost_utils.sync_global_devices("alone")
        return out
    t2, b = run(jax.devices()); t1, a = alone()  # compile both
    times = {{1: [], 2: []}}
    for _ in range(reps):
        times[2].append(run(jax.devices())[0])
        times[1].append(alone()[0])
    if jax.process_index() == 0:
        diff = max(float(jnp.max(jnp.abs(a.summary[k] - b.summary[k]) /
                             (jnp.max(jnp.abs(a.summary[k])) + 1e-300))) for k in a.summary)
        best = {{d: min(v) for d, v in times.items()}}
        print(json.dumps({{"figure": "processes", "cases": n, "group_size": g,
                          "cases_per_s_1proc": n / best[1], "cases_per_s_2proc": n / best[2],
                          "speedup": best[1] / best[2], "times_s": times,
                          "compile_and_first_run_s": [t1, t2],
                          "max_rel_diff_1proc_vs_2proc": diff}}))
    jax.distributed.shutdown()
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
        r = jg.simulate(model, jg.LevelFlight(a * jg.G0), throw=False, **SIM)
        res[a] = {k: float(v) for k, v in jg.summarize(r).items()}
        res[a]["result"] = jg.result_message(r.result) or "successful"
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


def _two_processes(script: str) -> str:
    """Run `script` as two local `jax.distributed` processes; returns process 0's stdout."""
    import socket

    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = str(sk.getsockname()[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("XLA_FLAGS", None)
    procs = [subprocess.Popen([sys.executable, "-c", script, "--process", str(i), port], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate() for p in procs]
    for p, (_, err) in zip(procs, outs):
        if p.returncode != 0:
            raise RuntimeError(err[-3000:])
    return outs[0][0]


def _table(rows: list[dict]) -> str:
    """The figures as a Markdown table (what benchmarks/README.md records)."""
    out = ["| figure | result |", "|---|---|"]
    for r in rows:
        f = r["figure"]
        if f == "devices":
            txt = (f"{r['cases_per_s_1dev']:.1f} cases/s on 1 device, {r['cases_per_s_2dev']:.1f} "
                   f"on 2: **{r['speedup']:.2f}x** (max rel. diff {r['max_rel_diff_1dev_vs_2dev']:.1e})")
            f = f"{r['cases']}-case sweep, 1 vs 2 forced CPU devices (groups of {r['group_size']})"
        elif f == "processes":
            txt = (f"{r['cases_per_s_1proc']:.1f} cases/s in 1 process, {r['cases_per_s_2proc']:.1f} "
                   f"in 2: **{r['speedup']:.2f}x** (max rel. diff {r['max_rel_diff_1proc_vs_2proc']:.1e})")
            f = (f"{r['cases']}-case sweep, 1 vs 2 jax.distributed CPU processes (groups of "
                 f"{r['group_size']})")
        elif f == "batch":
            txt = f"{r['ms_per_case']:.2f} ms/case ({r['seconds']:.2f} s)"
            f = f"one batched sweep of {r['cases']} cases (1 device)"
        elif f == "memory":
            txt = (f"peak RSS **{r['peak_rss_MB']:.0f} MB**, {r['seconds']:.0f} s, "
                   f"{r['failed']} failed")
            f = f"summary-only study, {r['cases']} cases in {r['chunks']} chunks of {r['chunk']}"
        elif f == "float32":
            txt = (f"median {r['median_rel_error']:.1e}, worst {r['max_rel_error_over_metrics']:.1e} "
                   f"({next(iter(r['worst_metrics']))})")
            txt += f"; float32 solve results: {'; '.join(r['results_float32'])}"
            f = "float32 vs float64 summaries (error / metric's largest magnitude)"
        else:
            continue
        out.append(f"| {f} | {txt} |")
    return "\n".join(out)


def _emit(line: str, log: pathlib.Path | None, rows: list | None = None) -> None:
    for ln in line.strip().splitlines():
        if ln.startswith("{"):
            print(ln, flush=True)
            if rows is not None:
                rows.append(json.loads(ln))
            if log is not None:
                with open(log, "a") as f:
                    f.write(ln + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["devices", "processes", "batch", "memory", "float32", "all"])
    ap.add_argument("--cases", type=int, default=512, help="cases of the devices/processes sweeps")
    ap.add_argument("--group", type=int, default=64, help="group size of the processes figure")
    ap.add_argument("--sizes", default="64,256,1024", help="batch sizes of the batch figure")
    ap.add_argument("--memory-cases", default="128,10000", help="cases of the memory studies")
    ap.add_argument("--chunk", type=int, default=64, help="chunk size of the memory studies")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--mesh-size-mm", type=float, default=40.0)
    ap.add_argument("--duration", type=float, default=0.002)
    ap.add_argument("--transient", type=float, default=0.002)
    ap.add_argument("--quick", action="store_true",
                    help="tiny sizes (a check that every figure runs, not a measurement)")
    ap.add_argument("--log", type=pathlib.Path, default=None, help="append the JSON lines here")
    ap.add_argument("--table", type=pathlib.Path, default=None,
                    help="also write the Markdown table here")
    a = ap.parse_args(argv)
    if a.quick:
        a.cases, a.group, a.sizes, a.memory_cases, a.chunk, a.repeats = 16, 4, "8,16", "8,16", 8, 1
        a.duration = a.transient = 0.001
    setup = {"mesh_size": a.mesh_size_mm, "duration": a.duration, "transient": a.transient}
    todo = (["devices", "processes", "batch", "memory", "float32"] if a.what == "all"
            else [a.what])
    stamp = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "cpus": os.cpu_count()}
    rows: list[dict] = []
    _emit(json.dumps({"figure": "run", **stamp, **setup}), a.log)
    if "devices" in todo:
        s = _SETUP.format(x64=True, **setup) + _DEVICES.format(cases=a.cases, repeats=a.repeats)
        _emit(_python(s, env_extra={"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}),
              a.log, rows)
    if "processes" in todo:
        s = _SETUP.format(x64=True, **setup) + _PROCESSES.format(cases=a.cases, repeats=a.repeats,
                                                                 group=a.group)
        _emit(_two_processes(s), a.log, rows)
    if "batch" in todo:
        sizes = [int(x) for x in a.sizes.split(",")]
        _emit(_python(_SETUP.format(x64=True, **setup) + _BATCH.format(sizes=sizes,
                                                                       repeats=a.repeats)),
              a.log, rows)
    if "memory" in todo:
        import tempfile

        for n in [int(x) for x in a.memory_cases.split(",")]:
            with tempfile.TemporaryDirectory() as d:
                s = _SETUP.format(x64=True, **setup) + _MEMORY.format(cases=n, chunk=a.chunk)
                _emit(_python(s, str(pathlib.Path(d) / "s.nc")), a.log, rows)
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
        codes = {x64: sorted({out[x64][a_].pop("result") for a_ in out[x64]}) for x64 in out}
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
                          "median_rel_error": float(np.median(list(worst.values()))),
                          "results_float64": codes[True], "results_float32": codes[False]}),
              a.log,
              rows)
    table = _table(rows)
    print(f"\nscale-out figures ({stamp['date']}, {stamp['cpus']} CPUs; AGB, {a.mesh_size_mm:g} mm "
          f"casing mesh, {1e3 * a.duration:g} ms after {1e3 * a.transient:g} ms)\n{table}")
    if a.table is not None:
        a.table.write_text(table + "\n")


if __name__ == "__main__":
    main()
