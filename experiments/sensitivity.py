"""Sensitivity study: bearing radial loads and DTE RMS vs bearing stiffness and gear-shaft masses.

Across the level-flight envelope −50…+50 g (one vmapped program: vmap of the reverse-mode
Jacobian, `jaxgear.envelope_sensitivities`), the derivatives of each bearing's mean radial
load and of the DTE RMS with respect to every bearing stiffness (radial, axial, tilting) and to
the two gear-shaft disk masses, normalised to dimensionless elasticities E = (p/f) ∂f/∂p
(a 1 % change of p changes f by E %), so that engineers can rank the parameters.

Writes to experiments/out/:
- `sensitivity.md`: the elasticity table (worst case over the envelope, with its overload);
- `sensitivity.csv`: every elasticity (overload, metric, parameter, elasticity, derivative SI);
- `sensitivity_heatmap.png`: |E| at +50 g and −50 g, metrics × parameters;
- `sensitivity_envelope.png`: E of each metric vs overload for the five largest parameters.

Run: `python experiments/sensitivity.py [--quick]` (--quick: casing 40 mm, 3 overloads, short).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import jaxgear as jg

OUT = pathlib.Path(__file__).parent / "out"
METRICS = tuple(f"bearing{i}_radial_mean" for i in range(1, 5)) + ("dte_std",)
WRT = tuple(f"bearing{i}.k_{g}" for i in range(1, 5) for g in ("radial", "axial", "tilt")) + (
    "driving.disk_mass", "driven.disk_mass")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    case = jg.cases.agb_linear()
    if args.quick:
        case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
        accel_g = np.array([-50.0, 0.0, 50.0])
        st = {"duration": 2 / 575.0, "transient": 0.003, "sample_rate": 25600.0}
    else:
        accel_g = np.linspace(-50.0, 50.0, 11)
        st = {"duration": 0.01, "transient": 0.01, "sample_rate": 25600.0}
    model = jg.build(case)
    t = time.perf_counter()
    s = jg.envelope_sensitivities(model, accel_g, metrics=METRICS, wrt=WRT, mode="reverse", **st)
    E = np.asarray(s.elasticities())  # (n, M, P)
    print(f"{len(accel_g)} overloads × {len(METRICS)} metrics × {len(WRT)} parameters in "
          f"{time.perf_counter() - t:.1f} s")
    OUT.mkdir(exist_ok=True)
    (OUT / "sensitivity.md").write_text(
        "Elasticities (p/f) df/dp, worst case over the envelope "
        f"{accel_g.min():+.0f}…{accel_g.max():+.0f} g (AGB)\n\n" + s.table() + "\n")
    with open(OUT / "sensitivity.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["overload_g", "metric", "parameter", "elasticity", "derivative_SI"])
        J = np.asarray(s.jacobian)
        for k, a in enumerate(accel_g):
            for i, m in enumerate(METRICS):
                for j, p in enumerate(WRT):
                    w.writerow([a, m, p, E[k, i, j], J[k, i, j]])
    fig, axes = plt.subplots(1, 2, figsize=(14, 4), constrained_layout=True)
    vmax = np.abs(E).max()
    for ax, k in zip(axes, (int(np.argmax(accel_g)), int(np.argmin(accel_g)))):
        im = ax.imshow(np.abs(E[k]), cmap="viridis", vmin=0, vmax=vmax, aspect="auto")
        ax.set_xticks(range(len(WRT)), WRT, rotation=70, fontsize=7)
        ax.set_yticks(range(len(METRICS)), METRICS, fontsize=8)
        ax.set_title(f"|elasticity| at {accel_g[k]:+.0f} g")
    fig.colorbar(im, ax=axes, label="|(p/f) ∂f/∂p|")
    fig.savefig(OUT / "sensitivity_heatmap.png", dpi=120)
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.5),
                             constrained_layout=True)
    for i, (ax, m) in enumerate(zip(axes, METRICS)):
        top = np.argsort(-np.abs(E[:, i, :]).max(axis=0))[:5]
        for j in top:
            ax.plot(accel_g, E[:, i, j], marker="o", label=WRT[j])
        ax.set_xlabel("overload a_e / g")
        ax.set_title(m, fontsize=9)
        ax.legend(fontsize=6)
    axes[0].set_ylabel("elasticity")
    fig.savefig(OUT / "sensitivity_envelope.png", dpi=120)
    print(s.table())


if __name__ == "__main__":
    # JAX's persistent compilation cache: a second run of the study does not recompile
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    main()
