"""Shaft design study: minimum mass of both AGB shafts over the ±50 g envelope (docs/shaft-design.md).

Free parameters: the outer and bore diameters of the main segment of each shaft (the driving
shaft's segment 2, the driven shaft's segment 1, which carry the gears and the bearings) and
the bearing spans (the positions of bearing 2 on the driving shaft and bearing 3 on the driven
shaft). Minimise the total material mass of the two shafts subject to

- the worst-case DTE RMS over −50, 0, +50 g not above the baseline's (`MetricLimit`);
- the Goodman endurance check at the critical section of each shaft, with the bending-moment
  amplitude and the mean torque taken from the simulated internal forces (`ShaftStress`);
- the first bending natural frequency of each shaft on its bearings at least 20 % above the
  mesh frequency (`FrequencyMargin`);
- with `--case agb_rolling` (the same gearbox on catalogue rolling bearings), the shortest
  ISO 281 L10h of the four bearings over the envelope not below the baseline's
  (`BearingLife`). The default case keeps linear bearings: its study is the one the slow
  test re-runs (a rolling-bearing study compiles the contact model into every gradient).

The optimiser (`jaxgear.optimize`, L-BFGS) works on the JAX rebuild of the shafts (the casing
superelement kept). The optimum is then re-simulated from scratch twice: a fresh NumPy build
with the nominal casing superelement (the model the optimiser used: must match its reported
values to round-off) and a fully fresh `jaxgear.build` of the optimised case (the casing
re-meshed with the bores at the moved bearing positions).

Run: `python experiments/shaft_design.py [--steps 8] [--case agb_linear|agb_rolling|agb]
[--out experiments/out/shaft_design] [--time-budget SECONDS --chunk 2]` (the life constraint is
added when every bearing of the case is a rolling bearing). With a time budget the
optimisation runs in chunks of `--chunk` L-BFGS steps (each a fresh `jaxgear.optimize` from the
last iterate: the L-BFGS memory restarts; the first chunk is one step) and no chunk is begun
that would end after the budget. Writes `optimum.json` (the optimiser's result, first),
`summary.json`, `history.csv` and `shaft_design.png` (profiles and objective history).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxgear as jg
from jaxgear import geometry as geo
from jaxgear.design import _baseline_summary, _bending_frequencies

NAMES = ("driving.segment2.d_outer", "driving.segment2.d_inner",
         "driven.segment1.d_outer", "driven.segment1.d_inner", "bearing2.z", "bearing3.z")
LOWER = (0.030, 0.008, 0.040, 0.012, 0.190, 0.008)
UPPER = (0.050, 0.029, 0.060, 0.039, 0.225, 0.040)
ENVELOPE = (-50.0, 0.0, 50.0)
# case-hardened AISI 9310, core ultimate strength ~ 1200 MPa; corrected endurance limit of the
# shaft (surface, size, reliability, shoulder stress concentration) assumed 650 MPa; safety 1.5
S_E, S_UT, SAFETY = 650e6, 1200e6, 1.5


#: the AGB variants the study runs on (linear bearings; catalogue rolling bearings)
CASES = ("agb_linear", "agb_rolling", "agb")


def constraints(rolling: bool = False):
    """The study's constraints; with rolling bearings also the shortest L10h of the four."""
    out = (jg.MetricLimit("dte_rms"),
           jg.ShaftStress("driving", S_E, S_UT, SAFETY), jg.ShaftStress("driven", S_E, S_UT, SAFETY),
           jg.FrequencyMargin("driving", 0.2), jg.FrequencyMargin("driven", 0.2))
    if rolling:
        out += (jg.BearingLife([1, 2, 3, 4], relative=1.0),)
    return out


def _profile(shaft):
    z, ro, ri = [0.0], [], []
    for s in shaft.segments:
        z.append(z[-1] + s.length)
        ro.append(s.d_outer / 2)
        ri.append(s.d_inner / 2)
    return np.asarray(z), np.asarray(ro), np.asarray(ri)


def _figure(base_case, opt_case, history, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, which in zip(axes[:2], ("driving_shaft", "driven_shaft")):
        for case, style, label in ((base_case, "k-", "baseline"), (opt_case, "r--", "optimum")):
            shaft = getattr(case, which)
            z, ro, ri = _profile(shaft)
            zz = np.repeat(z, 2)[1:-1] * 1e3
            ax.plot(zz, np.repeat(ro, 2) * 1e3, style, label=label)
            ax.plot(zz, np.repeat(ri, 2) * 1e3, style)
            ax.plot(zz, -np.repeat(ro, 2) * 1e3, style)
            ax.plot(zz, -np.repeat(ri, 2) * 1e3, style)
            for n in shaft.nodes:
                if n.kind == "bearing":
                    ax.plot([n.z * 1e3], [0.0], "^" if style == "k-" else "v",
                            color=style[0], ms=8)
        ax.set_xlabel("z from shaft start (mm)")
        ax.set_ylabel("radius (mm)")
        ax.set_title(f"{which.replace('_', ' ')} (bearings: triangles)")
        ax.legend(fontsize=8)
    axes[2].plot(np.arange(len(history)), history, "o-")
    axes[2].set_xlabel("accepted iterate")
    axes[2].set_ylabel("J (mass ratio + penalty)")
    axes[2].set_title("objective history")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _worst(model, settings, metric):
    f = eqx.filter_jit(lambda m, a: jg.summarize(jg.simulate(m, jg.LevelFlight(a * jg.G0),
                                                              **settings))[metric])
    return np.asarray([float(f(model, a)) for a in ENVELOPE])


@eqx.filter_jit
def _evaluate(obj, z):
    """Every constraint, J, and the quantities reported of design `z`: one compiled program
    for the baseline, the optimum and a fresh build's own nominal design."""
    pt, ok = obj.point(z)
    out = {"objective": obj.objective_value(pt), "ok": ok}
    gs = [c(pt) for c in obj.constraints]
    for c, g in zip(obj.constraints, gs):
        out[c.label] = g
    pen = sum((jnp.maximum(g, 0.0) ** 2 for g in gs), jnp.asarray(0.0))
    out["J"] = jnp.where(ok, out["objective"] + obj.penalty * pen, jnp.inf)
    out["summary"] = pt.summary
    out["f_bending"] = pt.f_bending
    out["masses"] = pt.masses
    return out


def _has_rolling(model) -> bool:
    from jaxgear.rolling import RollingBearing

    return all(isinstance(b, RollingBearing) for b in model.bearings)


def _min_life(summary) -> float:
    return float(min(np.min(np.asarray(summary[f"bearing{i}_L10h"])) for i in range(1, 5)))


def _chunked_optimize(obj, steps: int, time_budget: float | None, chunk: int, verbose: bool,
                      t_start: float):
    """`jg.optimize` in chunks of `chunk` steps (each chunk restarts the L-BFGS memory; with a
    budget the first chunk is a single step) until
    `steps` steps are done or the next chunk would end more than `time_budget` seconds after
    `t_start` (a `time.perf_counter()`; the chunk's time estimated from the last one's).
    Returns `(z, params, J history, params history, stopped, log)`."""
    z, hist, ph, log, stopped, done, last = None, [], [], [], "max_steps", 0, None
    while done < steps:
        # with a budget the first chunk is one step (it carries the compilation): the earliest
        # estimate of a step's time
        n = min(1 if (time_budget is not None and done == 0) else chunk, steps - done)
        t0 = time.perf_counter()
        res = jg.optimize(obj, z, steps=n, verbose=verbose)
        last = time.perf_counter() - t0
        h = np.asarray(res.history)
        if not hist:
            hist, ph = list(h), list(np.asarray(res.params_history))
        else:  # a chunk starts at the previous chunk's last iterate
            hist += list(h[1:])
            ph += list(np.asarray(res.params_history)[1:])
        log += [f"[chunk from step {done}] {line}" for line in res.log]
        z, stopped = res.z, res.stopped
        done += n
        elapsed = time.perf_counter() - t_start
        if verbose:
            print(f"chunk done: {done} steps, {elapsed:.0f} s so far, last chunk {last:.0f} s",
                  flush=True)
        if stopped != "max_steps":
            break
        # the next chunk's time: the last one's per step (the first chunk's, compilation
        # included, taken as the whole next chunk's)
        n_next = min(chunk, steps - done)
        est = last if done == n else last / n * n_next
        if time_budget is not None and done < steps and elapsed + est > time_budget:
            stopped = f"time budget ({done} steps in {elapsed:.0f} s)"
            break
    return z, obj.design.to_params(z), np.asarray(hist), np.asarray(ph), stopped, log


def main(*, steps: int = 8, duration: float = 0.01, transient: float = 0.004,
         casing_mesh_size: float = 0.04, out: str | pathlib.Path = "experiments/out/shaft_design",
         stepsize_controller=None, verbose: bool = True, case_name: str = "agb_linear",
         time_budget: float | None = None, chunk: int | None = None) -> dict:
    """The study (module docstring). `time_budget` (s from the start of the run): stop the
    optimisation early when the next chunk of `chunk` L-BFGS steps would end after it (None:
    no limit; `chunk=None`: one `jg.optimize` run of `steps` steps)."""
    if case_name not in CASES:
        raise ValueError(f"shaft_design: case {case_name!r} must be one of {', '.join(CASES)}")
    t_run = time.perf_counter()
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    case = jg.cases.get(case_name)
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=casing_mesh_size))
    model = jg.build(case)
    rolling = _has_rolling(model)
    settings = {"duration": duration, "transient": transient}
    if stepsize_controller is not None:
        settings["stepsize_controller"] = stepsize_controller
    design = jg.BoundedDesign(NAMES, LOWER, UPPER)
    cons = constraints(rolling)
    with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
        obj = jg.ShaftDesignObjective(model, design, ENVELOPE, constraints=cons,
                                      penalty=100.0, **settings)
        z0 = design.from_params(dict(zip(design.names, obj.baseline)))
        e0 = _evaluate(obj, z0)
        t0 = {c.label: float(e0[c.label]) for c in cons}
        if verbose:
            print("baseline:", json.dumps(t0), flush=True)
        t_opt = time.perf_counter()
        z, params, history, params_history, stopped, log = _chunked_optimize(
            obj, steps, time_budget, chunk or steps, verbose, t_run)
        t_opt = time.perf_counter() - t_opt
        e1 = _evaluate(obj, z)
        t1 = {c.label: float(e1[c.label]) for c in cons}
        reported = e1["summary"]
        reported_dte = np.asarray(reported["dte_rms"])
        opt = {n: float(v) for n, v in params.items()}
        keys = {geo.geometry_keys(model, n): v for n, v in opt.items()}
        # the optimiser's result first (kept should a re-simulation fail)
        (out / "optimum.json").write_text(json.dumps(
            {"parameters_optimum": opt, "J_history": [float(v) for v in history],
             "stopped": stopped, "log": list(log), "g_baseline": t0, "g_optimum": t1,
             "dte_rms_reported": reported_dte.tolist(), "optimisation_wall_s": t_opt}, indent=2))
        # re-simulation 1: a fresh NumPy build of the optimum with the nominal casing
        # superelement (the optimiser's model), simulated over the envelope by plain simulate
        # (the baseline's compiled program: the nominal case's static fields swapped in)
        fresh_own = geo.fresh_build(model, keys, keep_casing=True)
        fresh = dataclasses.replace(fresh_own, case=model.case)
        fsum = _baseline_summary(fresh, obj.accel_g, settings)[0]
        dte_fresh = np.asarray(fsum["dte_rms"])
        f_fresh = [float(_bending_frequencies(fresh_own, s)[0]) for s in (0, 1)]
        # re-simulation 2: a fully fresh jaxgear.build of the optimised case (casing re-meshed)
        opt_case = geo.rebuild_case(model, keys)
        full = jg.build(opt_case)
        fullsum = _baseline_summary(full, obj.accel_g, settings)[0]
        dte_full = np.asarray(fullsum["dte_rms"])
        dte_base = np.asarray(obj.baseline_summary["dte_rms"])
    masses0 = np.asarray(obj.baseline_masses)
    masses1 = np.asarray(geo.masses(model, keys))
    active = {}
    for c in cons:
        g = t1[c.label]
        active[c.label] = {"g_baseline": t0[c.label], "g_optimum": g, "active": bool(g > -0.02)}
    for c in cons:  # the fresh build's frequencies (NumPy substructures)
        if isinstance(c, jg.FrequencyMargin):
            f1 = f_fresh[0 if c.shaft == "driving" else 1]
            active[c.label]["g_fresh_build_first_mode"] = (1 + c.margin) * float(model.f_mesh) / f1 - 1
    ref_dte = float(np.max(dte_base))
    active["worst-case dte_rms"]["g_fresh_build"] = float(np.max(dte_fresh) / ref_dte - 1)
    active["worst-case dte_rms"]["g_full_rebuild"] = float(np.max(dte_full) / ref_dte - 1)
    life = None
    if rolling:
        lb = _min_life(obj.baseline_summary)
        life = {"baseline": lb, "optimum": _min_life(reported), "fresh_build": _min_life(fsum),
                "full_rebuild": _min_life(fullsum),
                "per_bearing_optimum": {f"bearing{i}": np.asarray(reported[f"bearing{i}_L10h"]).tolist()
                                        for i in range(1, 5)},
                "per_bearing_baseline": {f"bearing{i}": np.asarray(obj.baseline_summary[f"bearing{i}_L10h"]).tolist()
                                         for i in range(1, 5)}}
        label = next(c.label for c in cons if isinstance(c, jg.BearingLife))
        active[label]["g_fresh_build"] = lb / life["fresh_build"] - 1
        active[label]["g_full_rebuild"] = lb / life["full_rebuild"] - 1
    summary = {
        "case": case_name,
        "rolling_bearings": rolling,
        "parameters_baseline": dict(zip(design.names, map(float, obj.baseline))),
        "parameters_optimum": opt,
        "mass_baseline_kg": masses0.tolist(),
        "mass_optimum_kg": masses1.tolist(),
        "mass_ratio": float(masses1.sum() / masses0.sum()),
        "J_history": [float(v) for v in history],
        "stopped": stopped,
        "log": list(log),
        "constraints": active,
        "dte_rms_baseline": dte_base.tolist(),
        "dte_rms_reported": reported_dte.tolist(),
        "dte_rms_fresh_build_nominal_casing": dte_fresh.tolist(),
        "dte_rms_fresh_build_full": dte_full.tolist(),
        "resimulation_rel_error": float(np.max(np.abs(dte_fresh - reported_dte) / np.abs(reported_dte))),
        "full_rebuild_rel_difference": float(np.max(np.abs(dte_full - reported_dte) / np.abs(reported_dte))),
        "f_bending_hz": {"baseline": np.asarray(e0["f_bending"]).tolist(),
                         "optimum": np.asarray(e1["f_bending"]).tolist(),
                         "fresh_build": f_fresh},
        "min_L10h_h": life,
        "f_mesh_hz": float(model.f_mesh),
        "envelope_g": list(ENVELOPE),
        "settings": {"duration": duration, "transient": transient, "casing_mesh_size": casing_mesh_size,
                     "steps": steps, "chunk": chunk, "time_budget_s": time_budget},
        "wall_s": {"optimisation": t_opt, "total": time.perf_counter() - t_run},
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    with open(out / "history.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["iterate", "J", *design.names])
        for k, (J, p) in enumerate(zip(history, params_history)):
            w.writerow([k, f"{J:.8g}", *(f"{v:.8g}" for v in p)])
    _figure(case, opt_case, history, out / "shaft_design.png")

    return summary


BASIS_WRT = ("driven.segment1.d_outer", "driving.segment2.d_inner", "driven.segment2.length",
             "bearing1.z")
BASIS_MEANS = ("bearing1_radial_mean", "bearing2_radial_mean", "bearing4_radial_mean",
               "center_distance_offset_mean")
BASIS_FLUCT = ("dte_rms", "dte_std", "casing_accel_x_rms")


def basis_errors(*, out: str | pathlib.Path = "experiments/out/shaft_basis", accel_g: float = 10.0,
                 casing_mesh_size: float = 0.04, treatments=None) -> dict:
    """Gradient error of each reduced-basis treatment against a central FD of a full rebuild.

    For every parameter of `BASIS_WRT` and basis treatment of `jaxgear.geometry.with_geometry`
    (`eigen`: the differentiated eigenproblem, the one used; `nominal`: the nominal basis
    frozen; `static`: the nominal basis plus static correction vectors), the forward-mode
    derivative of the metrics at `accel_g` against the central difference of
    `jaxgear.geometry.fresh_build` (a new NumPy build with its own Ritz basis, nominal casing
    superelement) and re-simulation: h = 1e-3 of a diameter or length, 50 µm of a position;
    constant solver steps, two mesh periods after 2 ms (as tests/test_shaft_jax_gradients.py).
    Writes `basis_errors.json`: per treatment, parameter and metric the relative error.
    """
    import diffrax as dfx
    import jax.numpy as jnp

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=casing_mesh_size))
    model = jg.build(case)
    geo.basis_selection(model)
    settings = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
                "stepsize_controller": dfx.ConstantStepSize()}
    metrics = BASIS_MEANS + BASIS_FLUCT
    man = jg.LevelFlight(accel_g * jg.G0)
    keys = [geo.geometry_keys(model, n) for n in BASIS_WRT]
    p0 = jnp.asarray([geo.nominal_value(model, k) for k in keys])

    def f_model(m, **extra):
        o = jg.summarize(jg.simulate(m, man, **settings, **extra))
        return jnp.stack([o[k] for k in metrics])

    f_jit = eqx.filter_jit(f_model)
    cache = out / "basis_fd.npy"
    if cache.exists():
        fd = np.load(cache)
    else:
        fd = []
        for k, v in zip(keys, np.asarray(p0)):
            h = 5e-5 if k[1] == "z" else 1e-3 * v
            fp, fm = (np.asarray(f_jit(dataclasses.replace(geo.fresh_build(model, {k: v + s * h}),
                                                           case=model.case))) for s in (1, -1))
            fd.append((fp - fm) / (2 * h))
        fd = np.stack(fd, axis=1)  # (metrics, params)
        np.save(cache, fd)
    result = {"accel_g": accel_g, "parameters": list(BASIS_WRT), "metrics": list(metrics),
              "fd": fd.tolist(), "treatments": {}}
    if (out / "basis_errors.json").exists():  # a partial re-run keeps the other treatments
        result["treatments"] = json.loads((out / "basis_errors.json").read_text())["treatments"]
    geo.static_correction_vectors(model, tuple(keys))  # concrete, outside jit
    for basis in treatments or geo.BASIS_TREATMENTS:
        def f(p, basis=basis):
            m = geo.with_geometry(model, dict(zip(keys, p)), basis=basis)
            return f_model(m, adjoint=dfx.ForwardMode())

        jac = np.asarray(eqx.filter_jit(jax.jacfwd(f))(p0))
        err = np.abs(jac - fd) / np.abs(fd)
        result["treatments"][basis] = {
            "jacobian": jac.tolist(), "rel_error": err.tolist(),
            "max_means": np.max(err[: len(BASIS_MEANS)], axis=0).tolist(),
            "max_fluct": np.max(err[len(BASIS_MEANS):], axis=0).tolist()}
        print(basis, "means", np.array2string(np.max(err[: len(BASIS_MEANS)], axis=0), precision=2),
              "fluct", np.array2string(np.max(err[len(BASIS_MEANS):], axis=0), precision=2), flush=True)
    (out / "basis_errors.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--duration", type=float, default=0.01)
    ap.add_argument("--transient", type=float, default=0.004)
    ap.add_argument("--casing-mesh-size", type=float, default=0.04)
    ap.add_argument("--out", default="experiments/out/shaft_design")
    ap.add_argument("--case", default="agb_linear", choices=CASES,
                    help="agb_linear: linear bearings; agb_rolling: catalogue rolling bearings "
                         "and the bearing-life constraint (agb: whichever bearings it has)")
    ap.add_argument("--time-budget", type=float, default=None,
                    help="seconds from the start: no optimisation chunk is begun that would "
                         "end after it (the re-simulations come after)")
    ap.add_argument("--chunk", type=int, default=None,
                    help="L-BFGS steps per optimize call with --time-budget (memory restarts)")
    ap.add_argument("--basis-errors", action="store_true",
                    help="measure the gradient error of the reduced-basis treatments instead")
    a = ap.parse_args()
    if a.basis_errors:
        basis_errors(out=a.out)
        raise SystemExit(0)
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    s = main(steps=a.steps, duration=a.duration, transient=a.transient,
             casing_mesh_size=a.casing_mesh_size, out=a.out, case_name=a.case,
             time_budget=a.time_budget, chunk=a.chunk)
    print(json.dumps({k: s[k] for k in ("mass_ratio", "stopped", "constraints",
                                        "resimulation_rel_error", "full_rebuild_rel_difference")},
                     indent=2))
