"""Cost of a gradient w.r.t. all shaft-geometry parameters, and the JAX shaft build time.

For the AGB case (casing mesh 40 mm) at one overload, times (warm, best of 3, interleaved so
that a shared machine loads both alike):

- the forward solve + summary of the built model (`simulate` + `summarize`);
- the same through the geometry rebuild (JAX shafts + Ritz basis + solve) at the nominal
  geometry: what one objective evaluation of a shaft design costs;
- reverse mode: the gradient of one metric w.r.t. every geometry parameter of the model
  (`jaxgear.geometry.geometry_names`, 24 for the AGB case), one checkpoint per step
  (`jaxgear.sensitivity.gradient_settings`), against the forward solve (target ≤ 5×);
- the JAX build of both shafts (jit, warm) against the NumPy build (`shaft_fe` +
  `condense_shaft`), and the JAX Ritz basis against the build's NumPy/SciPy one; plus the
  one-off compile time of the JAX shaft build.

Run: `python benchmarks/shaft_gradient.py [--duration 0.0035] [--transient 0.002]`; prints a
Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx
import numpy as np

import jaxgear as jg
from jaxgear import geometry as geo
from jaxgear import sensitivity as sens
from jaxgear._build import ritz_basis
from jaxgear.fe.shaft import condense_shaft, shaft_fe
from jaxgear.fe.shaft_jax import shaft_substructure


def _numpy_shafts(case, layouts):
    out = []
    for shaft, lay in ((case.driving_shaft, layouts[0]), (case.driven_shaft, layouts[1])):
        fe = shaft_fe([(s.length, s.d_outer, s.d_inner) for s in shaft.segments],
                      shaft.material.E, shaft.material.nu, shaft.material.rho,
                      required_z=[n.z for n in shaft.nodes] + [d.z for d in shaft.disks],
                      max_element_length=shaft.element_length)
        out.append(condense_shaft(fe, [(n.name, n.kind, n.z) for n in shaft.nodes],
                                  [(d.name, d.z, d.mass, d.Id, d.Ip) for d in shaft.disks],
                                  name=lay.name, origin=lay.origin))
    return out


def main(duration: float = 0.0035, transient: float = 0.002, accel_g: float = 20.0,
         metric: str = "dte_rms", repeat: int = 3) -> dict:
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))
    model = jg.build(case)
    man = jg.LevelFlight(accel_g * jg.G0)
    names = geo.geometry_names(model)
    lay = geo.model_layouts(model)
    geo.basis_selection(model)
    settings = {"duration": duration, "transient": transient}

    @eqx.filter_jit
    def forward(m):
        return jg.summarize(jg.simulate(m, man, **settings))[metric]

    steps = int(jg.simulate(model, man, **settings).num_steps)
    gset = {**settings, **sens.gradient_settings(steps)}
    f = sens.metric_function(model, man, [metric], names, **gset)
    p0 = sens.get_parameters(model, man, names)

    @eqx.filter_jit
    def through_rebuild(p):
        return f(p)[0]

    grad = eqx.filter_jit(jax.grad(lambda p: f(p)[0]))

    @eqx.filter_jit
    def build_jax(g0, g1):
        return shaft_substructure(lay[0], g0), shaft_substructure(lay[1], g1)

    geoms = (lay[0].nominal_geometry(), lay[1].nominal_geometry())
    t = time.perf_counter()
    jax.block_until_ready(build_jax(*geoms))
    compile_build = time.perf_counter() - t
    basis_jax = eqx.filter_jit(lambda m: geo.ritz_basis_jax(m, geo.basis_selection(model)))
    tasks = {
        "forward": lambda: forward(model),
        "forward_rebuild": lambda: through_rebuild(p0),
        "gradient": lambda: grad(p0),
        "build_jax": lambda: build_jax(*geoms),
        "build_numpy": lambda: _numpy_shafts(case, lay),
        "basis_jax": lambda: basis_jax(model),
        "basis_numpy": lambda: ritz_basis(model, model.settings.cutoff_frequency),
    }
    for fn in tasks.values():  # compile / warm up
        jax.block_until_ready(fn())
    best = dict.fromkeys(tasks, float("inf"))
    for _ in range(repeat):
        for k, fn in tasks.items():
            t = time.perf_counter()
            jax.block_until_ready(fn())
            best[k] = min(best[k], time.perf_counter() - t)
    g = grad(p0)
    out = {**best, "compile_build": compile_build, "n_params": len(names), "steps": steps,
           "ratio_gradient": best["gradient"] / best["forward"],
           "ratio_gradient_rebuild": best["gradient"] / best["forward_rebuild"],
           "grad_finite": bool(np.all(np.isfinite([float(v) for v in g.values()])))}
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.0035)
    ap.add_argument("--transient", type=float, default=0.002)
    args = ap.parse_args()
    with jax.numpy_rank_promotion("allow"):
        r = main(args.duration, args.transient)
    print(f"AGB case, casing 40 mm, {r['steps']} solver steps, {r['n_params']} geometry "
          "parameters (warm, best of 3)\n")
    print("| quantity | time (s) | ratio |\n|---|---|---|")
    print(f"| forward solve + summary | {r['forward']:.3f} | 1 |")
    print(f"| forward through the geometry rebuild | {r['forward_rebuild']:.3f} | "
          f"{r['forward_rebuild'] / r['forward']:.2f} |")
    print(f"| gradient w.r.t. all geometry parameters | {r['gradient']:.3f} | "
          f"{r['ratio_gradient']:.2f} |")
    print(f"| JAX build of both shafts (warm) | {r['build_jax']:.4f} | |")
    print(f"| NumPy build of both shafts | {r['build_numpy']:.4f} | |")
    print(f"| JAX shaft build, first call (compile) | {r['compile_build']:.2f} | |")
    print(f"| JAX Ritz basis (warm) | {r['basis_jax']:.4f} | |")
    print(f"| NumPy Ritz basis | {r['basis_numpy']:.4f} | |")
    print(f"\ngradient finite: {r['grad_finite']}")

