"""jaxgear benchmarks: one command, one table, CSV and JSON.

    python benchmarks/run.py            # the full benchmark (many minutes on 2 cores)
    python benchmarks/run.py --quick    # tiny durations, coarse casing mesh (for the tests)
    python benchmarks/run.py --only a,d --repeats 5 --out benchmarks/out

Benchmarks (accessory-gearbox case unless stated; see benchmarks/README.md):

- `a`: one overload case (level flight, +50 g), `--duration` (0.2 s) after the transient;
- `b`: the 11-case sweep −50 … +50 g (`jg.sweep`, one vmapped program);
- `c`: reverse-mode gradient of `summarize(...)["bearing3_radial_mean"]` of case `a` w.r.t.
  the four bearings' stiffness arrays `k` (6 each) and the disk masses of both shafts;
- `d`: the centrifuge rig on its 7.8 m arm at 58.6 r/min (≈ 30 g).

Every measurement runs in a fresh Python subprocess (so compile time is measured cold, and
the peak memory is that process's `resource.getrusage(RUSAGE_SELF).ru_maxrss`, i.e. the max
RSS of the whole process: Python + JAX runtime + model + XLA buffers and compile). Per
benchmark and code: compile time (first call minus the median warm call), cold time (first
call), warm time (median of `--repeats` calls after the first), peak RSS, DOF and mode count,
solver steps, and the error against a tight-tolerance reference run (Dopri8, rtol 1e-10,
atol 1e-12, same sample times): the max relative error of the bearing-load time histories
(per bearing `max_t |F − F_ref| / max_t |F_ref|`, xyz components, max over bearings) and the
relative error of the DTE RMS (fluctuation about the mean, as `summarize`'s `dte_rms`).

The SciPy baseline (`benchmarks/scipy_baseline.py`) integrates the same reduced equations in
NumPy with `scipy.integrate.solve_ivp`; its method and tolerance are chosen first by a
selection run (`select`), once per model: the fastest of RK45, DOP853, LSODA and Radau whose
error on a short window of that model is no larger than jaxgear's error at default settings on
the model's single-case benchmark (`a` for the AGB and the sweep, `d` for the rig).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import pickle
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REF_RTOL, REF_ATOL = 1e-10, 1e-12
SCIPY_METHODS = ("RK45", "DOP853", "LSODA", "Radau")
SCIPY_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)

TITLES = {
    "a": "AGB one case +50 g",
    "b": "AGB sweep 11 cases -50..+50 g",
    "c": "AGB gradient (reverse mode)",
    "d": "rig RotatingBase 30 g (58.6 rpm)",
}
TARGETS = {
    "a": "warm <= 1 s",
    "b": "warm <= 3 s; cold <= 40 s",
    "c": "<= 4x forward (a)",
    "d": "",
}


# ============================================================================================
# configuration
# ============================================================================================


def make_config(args) -> dict:
    quick = args.quick
    cfg = {
        "quick": quick,
        "out": str(Path(args.out).resolve()),
        "duration": args.duration if args.duration is not None else (0.002 if quick else 0.2),
        "transient": args.transient if args.transient is not None else (0.001 if quick else 0.02),
        "repeats": args.repeats if args.repeats is not None else (2 if quick else 3),
        "accel_g": 50.0,
        "sweep_g": [-50.0 + 10.0 * i for i in range(11)],
        "sweep_ref_g": [-50.0, 0.0, 50.0],
        "rig_radius": 7.8,
        "rig_rpm": 58.6,
        "casing_mesh": 0.04 if quick else None,  # None: the case's own mesh size
        "rig_casing_mesh": 0.03 if quick else None,
        "grad_reference": args.grad_reference,
        "select_duration": 0.002 if quick else 0.02,
        "select_transient": 0.001 if quick else 0.005,
        "scipy_methods": list(args.methods.split(",")) if args.methods else list(SCIPY_METHODS),
    }
    return cfg


# ============================================================================================
# worker side (runs in a fresh subprocess)
# ============================================================================================


def _setup_jax():
    import jax

    jax.config.update("jax_enable_x64", True)
    return jax


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def _load_model(cfg, name):
    with open(Path(cfg["out"]) / "models" / f"{name}.pkl", "rb") as f:
        return pickle.load(f)


def _maneuver(cfg, bench, accel_g=None):
    import jaxgear as jg

    if bench == "d":
        return jg.RotatingBase(cfg["rig_radius"], cfg["rig_rpm"])
    return jg.LevelFlight((cfg["accel_g"] if accel_g is None else accel_g) * jg.G0)


def _block(tree):
    import jax

    return jax.block_until_ready(tree)


def _timed(fn, repeats):
    t0 = time.perf_counter()
    out = _block(fn())
    cold = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = _block(fn())
        warm.append(time.perf_counter() - t0)
    return out, cold, warm


def _timing_record(cold, warm):
    med = statistics.median(warm) if warm else float("nan")
    return {"cold_s": cold, "warm_s": med, "warm_all_s": warm, "compile_s": cold - med if warm else float("nan")}


def _ref_kwargs(model):
    import diffrax as dfx

    ctrl = dfx.PIDController(rtol=REF_RTOL, atol=REF_ATOL, dtmax=0.25 / model.f_mesh)
    return {"solver": dfx.Dopri8(), "stepsize_controller": ctrl, "max_steps": 4_000_000}


def _save_outputs(cfg, tag, ts, loads, dte):
    import numpy as np

    np.savez(Path(cfg["out"]) / "raw" / f"{tag}.npz", ts=np.asarray(ts),
             bearing_loads=np.asarray(loads), dte=np.asarray(dte))


def worker_prepare(cfg, names):
    import dataclasses

    _setup_jax()
    import jaxgear as jg

    rec = {}
    for name in names:
        case = jg.cases.agb_linear() if name == "agb" else jg.cases.centrifuge_rig_linear()
        mesh = cfg["casing_mesh"] if name == "agb" else cfg["rig_casing_mesh"]
        if mesh is not None:
            case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=mesh))
        t0 = time.perf_counter()
        model = jg.build(case)
        build_s = time.perf_counter() - t0
        with open(Path(cfg["out"]) / "models" / f"{name}.pkl", "wb") as f:
            pickle.dump(model, f)
        rec[name] = {"build_s": build_s, "n_dof": model.n_dof, "n_modes": model.n_modes,
                         "f_mesh": model.f_mesh}
    return rec


def worker_jax(cfg, bench, reference=False):
    """jaxgear run of benchmark `bench` (default settings, or the tight reference)."""
    jax = _setup_jax()
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    import jaxgear as jg

    model = _load_model(cfg, "rig" if bench == "d" else "agb")
    rss_load = _maxrss_mb()
    kw = {"duration": cfg["duration"], "transient": cfg["transient"]}
    if reference:
        kw.update(_ref_kwargs(model))
    repeats = 0 if reference else cfg["repeats"]
    rec = {"n_dof": model.n_dof, "n_modes": model.n_modes}

    if bench in ("a", "d"):
        man = _maneuver(cfg, bench)
        res, cold, warm = _timed(lambda: jg.simulate(model, man, **kw), repeats)
        rec.update(steps=int(res.num_steps), samples=int(res.ts.shape[0]))
        _save_outputs(cfg, f"{'ref' if reference else 'jax'}_{bench}", res.ts, res.bearing_loads,
                      res.mesh["dte"])
    elif bench == "b":
        g = cfg["sweep_ref_g"] if reference else cfg["sweep_g"]
        accel = jnp.asarray(g)
        sw, cold, warm = _timed(lambda: jg.sweep(model, accel_g=accel, **kw), repeats)
        r = sw.responses
        steps = np.asarray(r.num_steps)
        rec.update(steps=int(steps.max()), steps_total=int(steps.sum()), cases=len(g),
                   samples=int(r.ts.shape[-1]))
        sel = [cfg["sweep_g"].index(x) for x in cfg["sweep_ref_g"]] if not reference else list(
            range(len(g)))
        _save_outputs(cfg, f"{'ref' if reference else 'jax'}_b", np.asarray(r.ts)[0],
                      np.asarray(r.bearing_loads)[sel], np.asarray(r.mesh["dte"])[sel])
    elif bench == "c":
        man = _maneuver(cfg, "a")
        params = {"k": tuple(b.k for b in model.bearings),
                      "disk_mass": tuple(s.disk_mass for s in model.substructures[:2])}

        def where(m):
            return tuple(b.k for b in m.bearings) + tuple(s.disk_mass for s in m.substructures[:2])

        # one checkpoint per solver step (jaxgear.sensitivity.gradient_settings), sized by a
        # probe solve at the same settings; the probe is not part of the timed call (its
        # time is recorded: sensitivities() runs it once and gets the metric values from it)
        from jaxgear.sensitivity import gradient_settings

        t0 = time.perf_counter()
        probe_steps = int(jg.simulate(model, man, **kw).num_steps)
        rec["probe_s"] = time.perf_counter() - t0
        rec["probe_steps"] = probe_steps
        gkw = dict(kw, **gradient_settings(probe_steps))

        def metric(p):
            m = eqx.tree_at(where, model, tuple(p["k"]) + tuple(p["disk_mass"]))
            return jg.summarize(jg.simulate(m, man, **gkw))["bearing3_radial_mean"]

        grad = jax.jit(jax.grad(metric))
        g, cold, warm = _timed(lambda: grad(params), repeats)
        flat = np.concatenate([np.ravel(np.asarray(x)) for x in jax.tree_util.tree_leaves(g)])
        rec.update(n_params=int(flat.size), grad_norm=float(np.linalg.norm(flat)),
                   steps=None)
        np.save(Path(cfg["out"]) / "raw" / f"{'ref' if reference else 'jax'}_c_grad.npy", flat)
    else:
        raise ValueError(f"unknown benchmark {bench!r}")
    rec.update(_timing_record(cold, warm))
    rec.update(rss_after_load_mb=rss_load, peak_rss_mb=_maxrss_mb())
    return rec


def _errors(loads, dte, loads_ref, dte_ref):
    """Max relative bearing-load error and relative DTE-RMS error (see module docstring)."""
    import numpy as np

    loads, loads_ref = np.asarray(loads), np.asarray(loads_ref)
    d = np.abs(loads[..., :3] - loads_ref[..., :3]).max(axis=(-3, -1))  # (…, 4): over t, xyz
    s = np.linalg.norm(loads_ref[..., :3], axis=-1).max(axis=-2)  # (…, 4)
    e_b = float(np.max(d / s))

    def drms(x):
        x = np.asarray(x)
        return np.sqrt(np.mean((x - x.mean(axis=-1, keepdims=True)) ** 2, axis=-1))

    e_d = float(np.max(np.abs(drms(dte) - drms(dte_ref)) / drms(dte_ref)))
    return e_b, e_d


def select_method(cfg, model, system, target_bearing, target_dte):
    """Choose the SciPy method/tolerance: fastest reaching jaxgear's default accuracy."""
    import scipy_baseline as sb

    from jaxgear.solve import sample_times

    ts = sample_times(model, cfg["select_duration"], cfg["select_transient"],
                      model.settings.sample_rate)
    dtmax = 0.25 / model.f_mesh
    ref = sb.simulate_scipy(system, ts, method="DOP853", rtol=1e-11, atol=1e-13, max_step=dtmax)
    goal_b = max(target_bearing, 1e-7)
    goal_d = max(target_dte, 1e-7)
    tries = []
    for method in cfg["scipy_methods"]:
        for rtol in SCIPY_RTOLS:
            try:
                r = sb.simulate_scipy(system, ts, method=method, rtol=rtol, atol=rtol * 1e-2,
                                      max_step=dtmax)
            except RuntimeError as e:
                tries.append({"method": method, "rtol": rtol, "ok": False, "error": str(e)})
                continue
            e_b, e_d = _errors(r.bearing_loads, r.dte, ref.bearing_loads, ref.dte)
            ok = e_b <= goal_b and e_d <= goal_d
            tries.append({"method": method, "rtol": rtol, "atol": rtol * 1e-2, "wall_s": r.wall,
                              "nfev": r.nfev, "bearing_err": e_b, "dte_rms_err": e_d, "ok": ok})
            if ok:
                break  # tighter tolerances of this method are only slower
    good = [t for t in tries if t["ok"]]
    if not good:
        raise RuntimeError(f"no SciPy method reached the target accuracy: {tries}")
    best = min(good, key=lambda t: t["wall_s"])
    return {"chosen": {"method": best["method"], "rtol": best["rtol"], "atol": best["atol"]},
                "goal_bearing": goal_b, "goal_dte": goal_d, "tries": tries, "ref_wall_s": ref.wall,
                "window_s": float(ts[-1])}


def worker_scipy(cfg, bench, method, rtol, atol, targets=None):
    """SciPy baseline of `bench`; with `targets` (bearing, DTE-RMS error), choose the method
    first (:func:`select_method`, on the AGB model) and use the choice."""
    _setup_jax()
    import numpy as np

    from jaxgear.solve import sample_times

    sys.path.insert(0, str(HERE))
    import scipy_baseline as sb

    selection = None
    model = _load_model(cfg, "rig" if bench == "d" else "agb")
    if targets is not None:
        # selected on this benchmark's own model and maneuver, against its own jaxgear errors
        man = _maneuver(cfg, "d" if bench == "d" else "a")
        selection = select_method(cfg, model, sb.export_reduced(model, man), *targets)
        method, rtol, atol = (selection["chosen"][k] for k in ("method", "rtol", "atol"))
    rss_load = _maxrss_mb()
    ts = sample_times(model, cfg["duration"], cfg["transient"], model.settings.sample_rate)
    dtmax = 0.25 / model.f_mesh
    cases = cfg["sweep_g"] if bench == "b" else [None]
    walls, nfev, loads, dte = [], [], [], []
    export_s = 0.0
    for g in cases:
        t0 = time.perf_counter()
        system = sb.export_reduced(model, _maneuver(cfg, bench, g))
        export_s += time.perf_counter() - t0
        r = sb.simulate_scipy(system, ts, method=method, rtol=rtol, atol=atol, max_step=dtmax)
        walls.append(r.wall)
        nfev.append(r.nfev)
        if bench != "b" or g in cfg["sweep_ref_g"]:
            loads.append(r.bearing_loads)
            dte.append(r.dte)
    tag = f"scipy_{bench}"
    if bench == "b":
        _save_outputs(cfg, tag, ts, np.stack(loads), np.stack(dte))
    else:
        _save_outputs(cfg, tag, ts, loads[0], dte[0])
    per_step = {"RK45": 6, "DOP853": 12}.get(method)
    steps = int(max(nfev) / per_step) if per_step else None
    return {"n_dof": model.n_dof, "n_modes": model.n_modes, "method": method, "rtol": rtol, "atol": atol,
                "cold_s": sum(walls), "warm_s": sum(walls), "warm_all_s": [sum(walls)], "compile_s": 0.0,
                "nfev": int(max(nfev)), "nfev_total": int(sum(nfev)), "steps": steps,
                "steps_note": "≈ nfev / stages (incl. rejected)" if per_step else "n/a",
                "export_s": export_s, "rss_after_load_mb": rss_load, "peak_rss_mb": _maxrss_mb(),
                "cases": len(cases), "selection": selection}


def run_worker(args):
    cfg = json.loads(Path(args.config).read_text())
    kind, _, rest = args.worker.partition(":")
    if kind == "prepare":
        rec = worker_prepare(cfg, rest.split(","))
    elif kind == "jax":
        rec = worker_jax(cfg, rest)
    elif kind == "ref":
        rec = worker_jax(cfg, rest, reference=True)
    elif kind == "scipy":
        bench, method, rtol, atol = rest.split(",")
        rec = worker_scipy(cfg, bench, method, float(rtol), float(atol))
    elif kind == "scipy+select":
        bench, tb, td = rest.split(",")
        rec = worker_scipy(cfg, bench, None, None, None, targets=(float(tb), float(td)))
    else:
        raise SystemExit(f"unknown worker {args.worker!r}")
    Path(args.result).write_text(json.dumps(rec, indent=1, default=float))


# ============================================================================================
# parent side
# ============================================================================================


def spawn(cfg_path: Path, worker: str, out: Path, log) -> dict:
    res_path = out / "raw" / f"result_{worker.replace(':', '_').replace(',', '_')}.json"
    if res_path.exists():
        res_path.unlink()
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", worker, "--config",
           str(cfg_path), "--result", str(res_path)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    log.write(f"### {worker} rc={p.returncode} wall={wall:.1f}s\n{p.stdout}\n{p.stderr}\n")
    log.flush()
    if p.returncode != 0:
        tail = "\n".join(p.stderr.strip().splitlines()[-15:])
        raise RuntimeError(f"benchmark worker {worker!r} failed (rc={p.returncode}):\n{tail}")
    rec = json.loads(res_path.read_text())
    rec["process_wall_s"] = wall
    return rec


def _load_raw(out: Path, tag: str):
    import numpy as np

    d = np.load(out / "raw" / f"{tag}.npz")
    return d["bearing_loads"], d["dte"]


def _fmt(x, spec):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


COLUMNS = ["bench", "code", "title", "n_dof", "n_modes", "steps", "compile_s", "cold_s",
           "warm_s", "warm_runs", "peak_rss_mb", "bearing_err", "dte_rms_err", "scipy_over_jax",
           "notes"]


def print_table(rows, file=sys.stdout):
    hdr = ("bench", "code", "DOF", "modes", "steps", "compile s", "cold s", "warm s",
           "peak RSS MB", "bearing err", "DTE-RMS err", "SciPy/jax", "notes")
    lines = []
    for r in rows:
        lines.append((r["bench"], r["code"], _fmt(r["n_dof"], "d"), _fmt(r["n_modes"], "d"),
                      _fmt(r["steps"], "d"), _fmt(r["compile_s"], ".2f"),
                      _fmt(r["cold_s"], ".2f"), _fmt(r["warm_s"], ".3f"),
                      _fmt(r["peak_rss_mb"], ".0f"), _fmt(r["bearing_err"], ".2e"),
                      _fmt(r["dte_rms_err"], ".2e"), _fmt(r["scipy_over_jax"], ".1f"),
                      r["notes"]))
    widths = [max(len(str(x)) for x in col) for col in zip(hdr, *lines)]
    for row in (hdr, *lines):
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths)).rstrip(), file=file)


def markdown_table(rows) -> str:
    """The table as Markdown (written as results.md, pasted into benchmarks/README.md)."""
    hdr = ["bench", "code", "DOF", "modes", "steps", "compile s", "cold s", "warm s",
           "peak RSS MB", "bearing err", "DTE-RMS err", "SciPy/jax", "notes"]
    lines = ["| " + " | ".join(hdr) + " |", "|" + "---|" * len(hdr)]
    for r in rows:
        cells = [r["bench"], r["code"], _fmt(r["n_dof"], "d"), _fmt(r["n_modes"], "d"),
                 _fmt(r["steps"], "d"), _fmt(r["compile_s"], ".1f"), _fmt(r["cold_s"], ".2f"),
                 _fmt(r["warm_s"], ".3f"), _fmt(r["peak_rss_mb"], ".0f"),
                 _fmt(r["bearing_err"], ".1e"), _fmt(r["dte_rms_err"], ".1e"),
                 _fmt(r["scipy_over_jax"], ".1f"), r["notes"]]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, rows, meta):
    (out / "results.md").write_text(markdown_table(rows))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in COLUMNS})
    (out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1,
                                                 default=float))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny durations (for the tests)")
    ap.add_argument("--only", default="a,b,c,d", help="benchmarks to run, e.g. a,d")
    ap.add_argument("--repeats", type=int, default=None, help="warm runs (median reported)")
    ap.add_argument("--duration", type=float, default=None, help="kept window, s (0.2)")
    ap.add_argument("--transient", type=float, default=None, help="transient, s (0.02)")
    ap.add_argument("--no-scipy", action="store_true", help="skip the SciPy baseline")
    ap.add_argument("--no-reference", action="store_true", help="skip the reference runs")
    ap.add_argument("--grad-reference", action="store_true",
                    help="also compute the gradient at the reference tolerance (costly)")
    ap.add_argument("--methods", default=None, help="SciPy methods to try (RK45,DOP853,...)")
    ap.add_argument("--out", default=str(HERE / "out"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--config", help=argparse.SUPPRESS)
    ap.add_argument("--result", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return run_worker(args)

    cfg = make_config(args)
    benches = [b.strip() for b in args.only.split(",") if b.strip()]
    for b in benches:
        if b not in TITLES:
            raise SystemExit(f"--only: unknown benchmark {b!r} (choose from {sorted(TITLES)})")
    order = [b for b in ("a", "d", "c", "b") if b in benches]
    out = Path(cfg["out"])
    (out / "models").mkdir(parents=True, exist_ok=True)
    (out / "raw").mkdir(parents=True, exist_ok=True)
    cfg_path = out / "raw" / "config.json"
    cfg_path.write_text(json.dumps(cfg, indent=1))
    meta = {"config": cfg, "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                "machine": {"cpus": os.cpu_count(), "platform": sys.platform,
                             "python": sys.version.split()[0]},
                "reference": {"solver": "Dopri8", "rtol": REF_RTOL, "atol": REF_ATOL}}
    try:
        import diffrax
        import jax

        meta["machine"].update(jax=jax.__version__, diffrax=diffrax.__version__,
                               load_avg=os.getloadavg())
    except ImportError:
        pass
    try:
        def git(*a):
            return subprocess.run(["git", *a], cwd=HERE.parent, capture_output=True, text=True,
                                  check=False).stdout.strip()

        meta["git"] = {"head": git("rev-parse", "--short", "HEAD"),
                       "dirty_package_files": [ln.split()[-1] for ln in
                                               git("status", "--short", "jaxgear").splitlines()]}
    except OSError:
        pass
    rows: list[dict] = []
    log = open(out / "raw" / "log.txt", "w")  # noqa: SIM115 (kept open across the run)

    def say(msg):
        print(msg, flush=True)

    models = {"rig" if b == "d" else "agb" for b in order}
    models = sorted(models)
    say(f"[bench] building {models} ...")
    meta["build"] = spawn(cfg_path, "prepare:" + ",".join(models), out, log)
    jax_rec: dict[str, dict] = {}
    scipy_choice: dict[str, dict] = {}  # per model: "agb" (a, b) and "rig" (d)
    for b in order:
        say(f"[bench] {b}: {TITLES[b]} (jaxgear)")
        rec = spawn(cfg_path, f"jax:{b}", out, log)
        err_b = err_d = None
        note = TARGETS[b]
        if not args.no_reference and (b != "c" or args.grad_reference):
            say(f"[bench] {b}: reference run")
            ref = spawn(cfg_path, f"ref:{b}", out, log)
            rec["reference"] = ref
            if b == "c":
                import numpy as np

                g = np.load(out / "raw" / "jax_c_grad.npy")
                gr = np.load(out / "raw" / "ref_c_grad.npy")
                err_b = float(np.max(np.abs(g - gr)) / np.max(np.abs(gr)))
                note += "; err = max |grad - grad_ref| / max |grad_ref|"
            else:
                err_b, err_d = _errors(*_load_raw(out, f"jax_{b}"), *_load_raw(out, f"ref_{b}"))
        if b == "b":
            note += f"; steps = max over cases; err over {cfg['sweep_ref_g']} g"
        if b == "c":
            fwd = jax_rec.get("a", {}).get("warm_s")
            if fwd:
                note += f"; grad/forward = {rec['warm_s'] / fwd:.2f}"
            note += f"; {rec['n_params']} parameters"
        jax_rec[b] = rec
        row = {"bench": b, "code": "jaxgear", "title": TITLES[b], "n_dof": rec["n_dof"],
                   "n_modes": rec["n_modes"], "steps": rec.get("steps"), "compile_s": rec["compile_s"],
                   "cold_s": rec["cold_s"], "warm_s": rec["warm_s"], "warm_runs": len(rec["warm_all_s"]),
                   "peak_rss_mb": rec["peak_rss_mb"], "bearing_err": err_b, "dte_rms_err": err_d,
                   "scipy_over_jax": None, "notes": note, "raw": rec}
        rows.append(row)
        if not args.no_scipy and b in ("a", "b", "d"):
            mname = "rig" if b == "d" else "agb"
            if mname not in scipy_choice:
                # target: jaxgear's own errors on the single-case benchmark of this model
                ja = next((r for r in rows if r["bench"] == ("d" if b == "d" else "a")), None)
                tb = ja["bearing_err"] if ja and ja["bearing_err"] is not None else 1e-3
                td = ja["dte_rms_err"] if ja and ja["dte_rms_err"] is not None else 1e-3
                say(f"[bench] {b}: SciPy method selection on the {mname} model (target "
                    f"bearing err {tb:.2e}, DTE-RMS err {td:.2e}) and baseline run")
                srec = spawn(cfg_path, f"scipy+select:{b},{tb!r},{td!r}", out, log)
                meta.setdefault("scipy_selection", {})[mname] = srec.pop("selection")
                scipy_choice[mname] = meta["scipy_selection"][mname]["chosen"]
                say(f"[bench]   chosen: {scipy_choice[mname]}")
                c = scipy_choice[mname]
            else:
                c = scipy_choice[mname]
                say(f"[bench] {b}: SciPy baseline ({c['method']}, rtol {c['rtol']:g})")
                srec = spawn(cfg_path, f"scipy:{b},{c['method']},{c['rtol']!r},{c['atol']!r}",
                             out, log)
            e_b = e_d = None
            if not args.no_reference:
                e_b, e_d = _errors(*_load_raw(out, f"scipy_{b}"), *_load_raw(out, f"ref_{b}"))
            vs_b, vs_d = _errors(*_load_raw(out, f"scipy_{b}"), *_load_raw(out, f"jax_{b}"))
            snote = (f"{c['method']} rtol {c['rtol']:g}; 1 run; vs jaxgear default: bearing "
                     f"{vs_b:.1e}, DTE-RMS {vs_d:.1e}")
            rows.append({"bench": b, "code": "scipy", "title": TITLES[b], "n_dof": srec["n_dof"],
                             "n_modes": srec["n_modes"], "steps": srec["steps"], "compile_s": None,
                             "cold_s": srec["cold_s"], "warm_s": srec["warm_s"], "warm_runs": 1,
                             "peak_rss_mb": srec["peak_rss_mb"], "bearing_err": e_b, "dte_rms_err": e_d,
                             "scipy_over_jax": srec["warm_s"] / rec["warm_s"], "notes": snote,
                             "raw": dict(srec, vs_jax_bearing_err=vs_b, vs_jax_dte_rms_err=vs_d)})
        write_outputs(out, rows, meta)
    meta["finished"] = time.strftime("%Y-%m-%d %H:%M:%S")
    write_outputs(out, rows, meta)
    log.close()
    print()
    print_table(rows)
    print(f"\nwritten: {out / 'results.csv'}, {out / 'results.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
