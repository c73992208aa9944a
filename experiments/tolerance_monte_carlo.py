"""Tolerance Monte Carlo of the AGB stage at −50, 0 and +50 g (docs/scale-out.md).

Manufacturing and assembly tolerances of the accessory-gearbox stage are sampled by Latin
hypercube and every sample is simulated at the three overloads with `jaxgear.study` (chunked,
written incrementally to `experiments/out/tolerance_monte_carlo/study.nc`, resumable):

| parameter                          | distribution                       | nominal   |
|------------------------------------|------------------------------------|-----------|
| `mesh.te_amplitude1` (TE at f_m)   | truncated normal 3.68 ± 0.6 µm in [2, 5.5] µm | 3.68 µm |
| `mesh.te_amplitude2` (TE at 2 f_m) | uniform 0.8 … 1.7 µm               | 1.23 µm   |
| `mesh.mesh.error.phases[0]`, `[1]` | uniform 0 … 2π                     |           |
| `mesh.mesh.error.runout1_phase`    | uniform 0 … 2π                     |           |
| `mesh.mesh.backlash.b0` (half gap) | uniform 60 … 120 µm                | 90 µm     |
| `bearing1.k_radial`, `bearing3.k_radial` | truncated normal ±10 % (1 σ) in ±25 % | case |

Reported (experiments/README.md, `out/tolerance_monte_carlo/report.txt`): mean, standard
deviation and 5/50/95 % quantiles of the mean and peak-to-peak radial bearing loads, of the DTE
fluctuation and of its f_m amplitude, per overload, the worst cases with their parameters and
the rank-correlation ranking. The DTE fluctuation metric is looked up by name (`dte_metric()`):
`dte_std` where the summary has it (RMS about the mean), else `dte_rms` (which is the RMS
about the mean in summaries that have no `dte_std`).

Run from the repository root (a few minutes on a 2-core CPU with the defaults):

    python experiments/tolerance_monte_carlo.py [--n 128] [--chunk 32] [--mesh-size-mm 40]

Defaults keep it short: a coarse casing mesh (40 mm elements instead of the case's 20 mm), a
0.04 s window (one revolution of the driving shaft, so the pinion runout is seen over a whole
period) after a 0.01 s transient. The study is resumable: run it again after an
interruption and it continues from the last finished chunk.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import jaxgear as jg
from jaxgear.sampling import TruncatedNormal, Uniform
from jaxgear.study import report, study

OUT = pathlib.Path(__file__).resolve().parent / "out" / "tolerance_monte_carlo"
OVERLOADS_G = (-50.0, 0.0, 50.0)
UM = 1e-6


def dte_metric() -> str:
    """The summary name of the DTE fluctuation (RMS about the mean)."""
    return "dte_std" if "dte_std" in jg.SUMMARY_NAMES else "dte_rms"


def parameters(case) -> dict:
    """The tolerance distributions (SI) around the nominal `case`."""
    k1 = case.bearings[0].k_radial
    k3 = case.bearings[2].k_radial
    return {
        "mesh.te_amplitude1": TruncatedNormal(3.68 * UM, 0.6 * UM, 2.0 * UM, 5.5 * UM),
        "mesh.te_amplitude2": Uniform(0.8 * UM, 1.7 * UM),
        "mesh.mesh.error.phases[0]": Uniform(0.0, 2 * math.pi),
        "mesh.mesh.error.phases[1]": Uniform(0.0, 2 * math.pi),
        "mesh.mesh.error.runout1_phase": Uniform(0.0, 2 * math.pi),
        "mesh.mesh.backlash.b0": Uniform(60 * UM, 120 * UM),
        "bearing1.k_radial": TruncatedNormal(k1, 0.1 * k1, 0.75 * k1, 1.25 * k1),
        "bearing3.k_radial": TruncatedNormal(k3, 0.1 * k3, 0.75 * k3, 1.25 * k3),
    }


def main(n: int = 128, chunk: int = 32, mesh_size_mm: float = 40.0, duration: float = 0.04,
         transient: float = 0.01, out: pathlib.Path = OUT, seed: int = 2026) -> str:
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                mesh_size=mesh_size_mm * 1e-3))
    model = jg.build(case)
    dte = dte_metric()
    metrics = [f"bearing{i}_radial_mean" for i in range(1, 5)] + [
        f"bearing{i}_radial_p2p" for i in range(1, 5)] + [dte, "dte_fm_amp", "dte_mean"]
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = study(model, parameters(case), n=n, store=out / "study.nc", overloads_g=OVERLOADS_G,
                metrics=metrics, chunk_size=chunk, seed=seed, progress=True,
                duration=duration, transient=transient)
    wall = time.perf_counter() - t0
    text = report(res, metrics)
    head = (f"AGB tolerance Monte Carlo: {n} LHS samples x {len(OVERLOADS_G)} overloads, "
            f"chunks of {chunk}, casing mesh {mesh_size_mm:g} mm, window {duration:g} s after "
            f"{transient:g} s, {wall:.0f} s wall for this invocation (build excluded; a finished "
            f"store is only re-read)\nDTE fluctuation metric: {dte}\n")
    (out / "report.txt").write_text(head + text + "\n")
    return head + text


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--mesh-size-mm", type=float, default=40.0)
    ap.add_argument("--duration", type=float, default=0.04)
    ap.add_argument("--transient", type=float, default=0.01)
    a = ap.parse_args()
    print(main(a.n, a.chunk, a.mesh_size_mm, a.duration, a.transient))
