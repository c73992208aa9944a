"""Speed sweep of the light-load AGB case, up and down: the backlash jump and its hysteresis.

    python experiments/speed_sweep.py [--case examples/agb_light_load.toml] [--rpm 4000:7000:50]
                                      [--mesh-size-mm 40] [--out experiments/out/speed_sweep]

Builds the case (casing meshed at `--mesh-size-mm`), sweeps the mesh-periodic steady state
(runouts dropped, docs/steady-state.md#periods) up and down over `--rpm` with continuation,
and writes `speed_sweep.csv` (both directions), `speed_sweep.png` (the curves overlaid),
`campbell.png` and `summary.md` (the jump speeds, the hysteresis band, the peak). Uses the
persistent compilation cache.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _speeds(text):
    a, b, s = (float(x) for x in text.split(":"))
    n = round((b - a) / s) + 1
    return [a + i * s for i in range(n)]


def main(case_path=None, rpm=None, mesh_size_mm=40.0, out=None):
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jaxgear as jg
    from jaxgear.io import enable_compilation_cache
    from jaxgear.steady import sweep_figure

    enable_compilation_cache()
    case_path = case_path or ROOT / "examples" / "agb_light_load.toml"
    rpm = rpm or _speeds("4000:7000:50")
    out = pathlib.Path(out or ROOT / "experiments" / "out" / "speed_sweep")
    out.mkdir(parents=True, exist_ok=True)
    case = jg.load_case(case_path)
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                mesh_size=mesh_size_mm * 1e-3))
    t0 = time.perf_counter()
    model = jg.build(case)
    t_build = time.perf_counter() - t0
    sweeps, times = [], {}
    for d in ("up", "down"):
        t0 = time.perf_counter()
        sweeps.append(jg.speed_sweep(model, rpm, jg.LevelFlight(), direction=d,
                                     runouts="drop"))
        times[d] = time.perf_counter() - t0
    up, dn = sweeps
    fig = sweep_figure(sweeps, title=f"{case.name}: steady state against speed")
    fig.savefig(out / "speed_sweep.png", dpi=110)
    cfig = jg.campbell(model, np.linspace(rpm[0], rpm[-1], 7), max_frequency=6000.0)
    cfig.savefig(out / "campbell.png", dpi=110)
    keys = list(up.metrics)
    with open(out / "speed_sweep.csv", "w", encoding="utf-8") as fh:
        fh.write(",".join(["direction", "rpm", *keys, "stable", "converged", "jumped"]) + "\n")
        for sw in sweeps:
            for i, r in enumerate(sw.rpm):
                vals = [sw.direction, repr(float(r)), *(repr(float(sw.metrics[k][i])) for k in keys),
                        str(int(sw.stable[i])), str(int(sw.converged[i])), str(int(sw.jumped[i]))]
                fh.write(",".join(vals) + "\n")
    # jump speeds: the largest change of the DTE fluctuation between neighbouring speeds
    res = {"case": str(case_path), "n_dof": model.n_dof, "n_modes": model.n_modes,
           "build_s": t_build, "sweep_s": times, "speeds": len(rpm)}
    for sw in sweeps:
        v = sw.metrics["dte_std"]
        i = int(np.nanargmax(np.abs(np.diff(v))))
        res[f"jump_{sw.direction}_rpm"] = [float(sw.rpm[i]), float(sw.rpm[i + 1])]
        res[f"jump_{sw.direction}_dte_std_um"] = [float(v[i] * 1e6), float(v[i + 1] * 1e6)]
        res[f"peak_{sw.direction}_dte_std_um"] = float(np.nanmax(v) * 1e6)
        res[f"failures_{sw.direction}"] = len(sw.failures)
        res[f"unstable_{sw.direction}"] = int((~sw.stable & sw.converged).sum())
        res[f"min_mesh_force_{sw.direction}_N"] = float(np.nanmin(sw.metrics["mesh_force_normal_min"]))
    a_up = up.metrics["dte_std"]
    a_dn = dn.metrics["dte_std"][::-1]
    band = np.flatnonzero(np.abs(a_up - a_dn) > 0.2 * np.maximum(a_up, a_dn))
    res["hysteresis_band_rpm"] = ([float(up.rpm[band[0]]), float(up.rpm[band[-1]])]
                                  if band.size else None)
    (out / "summary.json").write_text(json.dumps(res, indent=1), encoding="utf-8")
    print(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default=None)
    p.add_argument("--rpm", default="4000:7000:50")
    p.add_argument("--mesh-size-mm", type=float, default=40.0)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    main(a.case, _speeds(a.rpm), a.mesh_size_mm, a.out)
    sys.exit(0)
