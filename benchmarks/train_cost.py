"""Cost of the three-shaft accessory train against the two-shaft AGB stage per simulated second
(docs/gear-trains.md).

Cases, both on rigid ground with the AGB's linear bearings, the AGB's potential-energy mesh
stiffness and its settings: the two-shaft `agb_linear` stage (one mesh, 4 bearings) and the
built-in `accessory_train` (input, idler, pad: two meshes, 6 bearings, the same parts). Measured
(warm: the first run compiles and is not counted; best of `--repeat`, the two cases
interleaved; the machine may be shared: say so when quoting): wall time of `jaxgear.simulate`
at 0 g, its solver steps, the wall time per simulated second (transient + window) and per
step, and the ratio train / pair.

Run: `python benchmarks/train_cost.py [--duration 0.02] [--transient 0.01] [--repeat 3]`;
prints a Markdown table.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax

jax.config.update("jax_enable_x64", True)

import jaxgear as jg


def _timed(model, duration, transient, repeat):
    def run():
        r = jg.simulate(model, jg.LevelFlight(accel=0.0), duration=duration, transient=transient)
        jax.block_until_ready(r.ts)
        return r

    r = run()  # compiles
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = run()
        best = min(best, time.perf_counter() - t0)
    return best, int(r.num_steps)


def main(duration=0.02, transient=0.01, repeat=3):
    pair = dataclasses.replace(jg.cases.agb_linear(), casing=jg.RigidCasing())
    train = jg.cases.TRAINS["accessory_train"]()
    models = {"agb_linear, rigid ground (2 shafts, 1 mesh)": jg.build(pair),
              "accessory_train (3 shafts, 2 meshes)": jg.build(train)}
    rows = {}
    for name, m in models.items():
        rows[name] = (*_timed(m, duration, transient, repeat), m.n_dof, m.n_modes)
    sim = duration + transient
    print(f"simulate at 0 g, {transient} s transient + {duration} s window, warm, best of "
          f"{repeat}\n")
    print("| case | DOF | modes | steps | wall [s] | wall per simulated s [s] | "
          "wall per step [ms] |")
    print("|---|---|---|---|---|---|---|")
    for name, (w, n, dof, modes) in rows.items():
        print(f"| {name} | {dof} | {modes} | {n} | {w:.3f} | {w / sim:.1f} | "
              f"{1e3 * w / n:.3f} |")
    (wp, npair, *_), (wt, ntr, *_) = rows.values()
    print(f"\nratio train / pair: wall {wt / wp:.2f}x, steps {ntr / npair:.2f}x, per step "
          f"{(wt / ntr) / (wp / npair):.2f}x")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.02)
    ap.add_argument("--transient", type=float, default=0.01)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    main(a.duration, a.transient, a.repeat)
