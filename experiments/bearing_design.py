"""Bearing stiffness design: minimise the smooth worst case of a metric across the envelope.

Design variables: the radial stiffness of the four bearings of the AGB case, bounded to
[1e8, 5e9] N/m (log-sigmoid map, `jaxgear.BoundedDesign`). Objective (`jaxgear.EnvelopeObjective`):
log-sum-exp (τ = 0.02) of the metric over the overload envelope, normalised by the baseline
worst case, plus a linear stiffness penalty w·mean(k/k0) (w = 0.02: stiffer bearings are
heavier). Optimiser: optax L-BFGS with a zoom line search (monotone decrease). The optimum is
rebuilt from a Case (new Ritz basis) and re-simulated from scratch with the default adaptive
solver, and compared with the baseline in a table.

Writes to experiments/out/: `bearing_design_history.png` (objective and stiffnesses per
iteration), `bearing_design.md` (baseline vs optimum table).

Run: `python experiments/bearing_design.py [--quick] [--metric dte_std|bearing1_radial_mean]`.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxgear as jg

OUT = pathlib.Path(__file__).parent / "out"
NAMES = tuple(f"bearing{i}.k_radial" for i in range(1, 5))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--metric", default="dte_std")
    ap.add_argument("--steps", type=int, default=15)
    args = ap.parse_args()
    case = jg.cases.agb_linear()
    if args.quick:
        case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
        envelope = (-50.0, 0.0, 50.0)
        st = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
                  "stepsize_controller": dfx.ConstantStepSize()}
        check = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0}
    else:
        envelope = (-50.0, -25.0, 0.0, 25.0, 50.0)
        st = {"duration": 0.01, "transient": 0.008, "sample_rate": 25600.0}
        check = {"duration": 0.03, "transient": 0.02, "sample_rate": 25600.0}
    model = jg.build(case)
    design = jg.BoundedDesign(NAMES, [1e8] * 4, [5e9] * 4)
    obj = jg.EnvelopeObjective(model, design, envelope, metric=args.metric, temperature=0.02,
                               penalty=0.02, **st)
    t = time.perf_counter()
    res = jg.optimize(obj, steps=args.steps)
    print(f"optimisation: {len(res.history) - 1} steps in {time.perf_counter() - t:.1f} s "
          f"({res.stopped}); J {float(res.history[0]):.5f} -> {float(res.history[-1]):.5f}")

    k = {n: float(res.params[n]) for n in NAMES}
    bearings = tuple(dataclasses.replace(b, k_radial=k[f"{b.name}.k_radial"])
                     for b in case.bearings)
    model_opt = jg.build(dataclasses.replace(case, bearings=bearings))
    acc = jnp.asarray(envelope)
    base = jg.sweep(model, accel_g=acc, keep_responses=False, **check).summary
    opt = jg.sweep(model_opt, accel_g=acc, keep_responses=False, **check).summary

    OUT.mkdir(exist_ok=True)
    rows = ["| quantity | baseline | optimum | change |", "|---|---|---|---|"]
    for n in NAMES:
        k0 = float(case.bearings[int(n[7]) - 1].k_radial)
        rows.append(f"| {n} (N/m) | {k0:.3g} | {k[n]:.3g} | {k[n] / k0 - 1:+.1%} |")
    for m in dict.fromkeys((args.metric, "dte_std",
                            *(f"bearing{i}_radial_mean" for i in range(1, 5)))):
        b, o = float(np.max(base[m])), float(np.max(opt[m]))
        rows.append(f"| worst {m} over envelope | {b:.4g} | {o:.4g} | {o / b - 1:+.2%} |")
    text = ("Bearing radial stiffness design (AGB), envelope "
            f"{envelope} g, objective {args.metric}; re-simulated from scratch\n\n"
            + "\n".join(rows) + "\n")
    (OUT / "bearing_design.md").write_text(text)
    print(text)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.5), constrained_layout=True)
    a1.plot(np.asarray(res.history), marker="o")
    a1.set_xlabel("L-BFGS iteration")
    a1.set_ylabel("smoothed objective J")
    a1.set_title("convergence")
    ph = np.asarray(res.params_history)
    for j, n in enumerate(NAMES):
        a2.semilogy(ph[:, j], marker="o", label=n)
    a2.set_xlabel("L-BFGS iteration")
    a2.set_ylabel("radial stiffness, N/m")
    a2.legend(fontsize=7)
    fig.savefig(OUT / "bearing_design_history.png", dpi=120)


if __name__ == "__main__":
    # JAX's persistent compilation cache: a second run of the study does not recompile
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    main()
