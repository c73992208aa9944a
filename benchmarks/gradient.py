"""Gradient cost relative to one forward solve, and peak memory.

For the AGB case (casing mesh 40 mm) at one overload, times (warm, best of 3):

- the forward solve + summary (`simulate` + `summarize`);
- reverse mode, gradient of one metric w.r.t. *all* differentiable array leaves of the model
  (`eqx.filter_grad`), with diffrax `RecursiveCheckpointAdjoint` at its default
  (`checkpoints=None`, ≈ log2(max_steps) checkpoints) and with one checkpoint per step
  (`jaxgear.sensitivity.gradient_settings`);
- forward mode (`diffrax.ForwardMode`): one JVP, and `jacfwd` over P named parameters;
- `BacksolveAdjoint` (tried; reported if it cannot be used).

Peak memory is XLA's compiled temporary-buffer size (`Compiled.memory_analysis()`), i.e. the
working memory of the program, plus the process peak RSS.

Run: `python benchmarks/gradient.py [--duration 0.0035] [--transient 0.002]`; prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp

import jaxgear as jg
from jaxgear import sensitivity as sens


def _time(fn, *args, repeat=3):
    out = fn(*args)
    jax.block_until_ready(out)
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def _compile(f, *args):
    t = time.perf_counter()
    c = jax.jit(f).lower(*args).compile()
    tc = time.perf_counter() - t
    mem = c.memory_analysis()
    return c, tc, (mem.temp_size_in_bytes / 1e6 if mem is not None else float("nan"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=0.0035)
    ap.add_argument("--transient", type=float, default=0.002)
    ap.add_argument("--metric", default="dte_std")
    args = ap.parse_args()

    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
    model = jg.build(case)
    man = jg.LevelFlight(5 * jg.G0)
    kw = {"duration": args.duration, "transient": args.transient, "sample_rate": 25600.0}
    dyn, static = eqx.partition(model, eqx.is_inexact_array)
    n_leaves = sum(x.size for x in jax.tree_util.tree_leaves(dyn))

    def metric(d, **extra):
        res = jg.simulate(eqx.combine(d, static), man, **kw, **extra)
        return jg.summarize(res)[args.metric]

    rows = []
    c, tc, mem = _compile(lambda d: metric(d), dyn)
    t_fwd = _time(c, dyn)
    steps = int(jg.simulate(model, man, **kw).num_steps)
    rows.append(("forward solve + summary", tc, t_fwd, 1.0, mem))

    g_set = sens.gradient_settings(steps)
    for label, extra in [
        ("reverse, RecursiveCheckpointAdjoint() default", {}),
        (f"reverse, checkpoint per step (max_steps = checkpoints = {g_set['max_steps']})", g_set),
    ]:
        c, tc, mem = _compile(jax.grad(lambda d, e=extra: metric(d, **e)), dyn)
        t = _time(c, dyn)
        rows.append((label + f", all {n_leaves} array entries", tc, t, t / t_fwd, mem))
    try:
        c, tc, mem = _compile(jax.grad(lambda d: metric(d, adjoint=dfx.BacksolveAdjoint())), dyn)
        t = _time(c, dyn)
        rows.append(("reverse, BacksolveAdjoint", tc, t, t / t_fwd, mem))
    except Exception as e:  # noqa: BLE001 - the failure is reported in the table
        rows.append((f"reverse, BacksolveAdjoint: unusable ({type(e).__name__})", float("nan"),
                     float("nan"), float("nan"), float("nan")))

    tangent = jax.tree_util.tree_map(jnp.ones_like, dyn)
    c, tc, mem = _compile(
        lambda d, v: jax.jvp(lambda x: metric(x, adjoint=dfx.ForwardMode()), (d,), (v,)),
        dyn, tangent)
    t = _time(c, dyn, tangent)
    rows.append(("forward mode, one JVP (ForwardMode)", tc, t, t / t_fwd, mem))

    wrt = ("bearing1.k_radial", "bearing2.k_radial", "bearing3.k_radial", "bearing4.k_radial",
           "driving.disk_mass", "driven.disk_mass", "overload", "mesh.te_amplitude")
    p0 = sens.get_parameters(model, man, wrt)
    for mode, extra in [("forward", {"adjoint": dfx.ForwardMode()}), ("reverse", g_set)]:
        f = sens.metric_function(model, man, (args.metric,), wrt, **kw, **extra)
        jac = jax.jacfwd(f) if mode == "forward" else jax.jacrev(f)
        c, tc, mem = _compile(jac, p0)
        t = _time(c, p0)
        rows.append((f"{mode} mode, jac{mode[:3]} of 1 metric over {len(wrt)} named parameters",
                     tc, t, t / t_fwd, mem))

    print(f"AGB (casing 40 mm), {model.n_dof} DOF, {model.n_modes} modes, {steps} solver steps, "
          f"duration {args.duration} s + transient {args.transient} s, metric {args.metric}, "
          f"device {jax.devices()[0].platform}\n")
    print("| computation | compile s | run s | × forward | XLA temp MB |")
    print("|---|---|---|---|---|")
    for label, tc, t, r, mem in rows:
        print(f"| {label} | {tc:.1f} | {t:.3f} | {r:.2f} | {mem:.0f} |")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nprocess peak RSS: {rss:.0f} MB")


if __name__ == "__main__":
    main()
