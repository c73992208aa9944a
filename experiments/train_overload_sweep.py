"""Overload sweep of the built-in three-shaft accessory train (input → idler → output pad).

Sweeps the level-flight overload along body x, −50 g … +50 g, with one vmapped
`jaxgear.sweep` of `jaxgear.cases.TRAINS["accessory_train"]` (docs/gear-trains.md), and writes
to `experiments/out/train_overload_sweep/`:

- `summary.csv` — one row per overload, the summary names with the per-mesh
  `mesh_<name>_*` and per-bearing names of the train;
- `sensitivity.csv` — per mesh and per bearing: the quantity at 0 g and its change over
  −50 … +50 g (absolute and relative), for the mean normal mesh force, the DTE std, the mean
  contact stress, the mean centre-distance offset, and each bearing's mean radial load.

Run from the repository root:

    python experiments/train_overload_sweep.py   # 0.03 s window after a 0.015 s transient

`main(duration=..., transient=..., overloads_g=..., out=...)` runs the same code with other
settings.
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

import jaxgear as jg
from jaxgear import io as jio

OUT = pathlib.Path(__file__).resolve().parent / "out" / "train_overload_sweep"
OVERLOADS_G = (-50.0, -25.0, 0.0, 25.0, 50.0)
MESH_QUANTITIES = (("force_normal_mean", "N"), ("dte_std", "m"), ("contact_stress_mean", "Pa"),
                   ("center_distance_offset_mean", "m"))


def main(*, duration: float = 0.03, transient: float = 0.015,
         overloads_g=OVERLOADS_G, out: pathlib.Path = OUT) -> list[dict]:
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    train = jg.cases.TRAINS["accessory_train"]()
    t0 = time.perf_counter()
    model = jg.build(train)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    sw = jg.sweep(model, accel_g=np.asarray(overloads_g, dtype=float), duration=duration,
                  transient=transient, throw=False)
    jax.block_until_ready(sw.summary)
    t_solve = time.perf_counter() - t0
    codes = np.atleast_1d(jio._result_codes(sw.responses.result))
    print(f"build {t_build:.1f} s, sweep of {len(overloads_g)} cases {t_solve:.1f} s, "
          f"result codes {codes.tolist()}")
    jio.write_summary_csv(out / "summary.csv", jio.summary_rows(sw.summary, sw.overload_g))
    og = np.asarray(sw.overload_g)
    i0 = int(np.argmin(np.abs(og)))
    rows = []

    def add(kind, name, quantity, unit, y):
        y = np.asarray(y, dtype=float)
        span = float(y[-1] - y[0])
        rows.append({"kind": kind, "name": name, "quantity": quantity, "unit": unit,
                     "at_0g": float(y[i0]), "change_over_sweep": span,
                     "relative_change": span / abs(float(y[i0])) if y[i0] != 0 else float("nan")})

    for m in model.mesh_names:
        for q, u in MESH_QUANTITIES:
            add("mesh", m, q, u, sw.summary[f"mesh_{m}_{q}"])
    for i, b in enumerate(train.bearings, 1):
        add("bearing", b.name, "radial_mean", "N", sw.summary[f"bearing{i}_radial_mean"])
    with open(out / "sensitivity.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"{r['kind']:8s} {r['name']:12s} {r['quantity']:28s} at 0 g {r['at_0g']:12.5g} "
              f"{r['unit']:3s}  change −50…+50 g {r['change_over_sweep']:12.5g} "
              f"({100 * r['relative_change']:+.2f} %)")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.03)
    ap.add_argument("--transient", type=float, default=0.015)
    a = ap.parse_args()
    main(duration=a.duration, transient=a.transient)
