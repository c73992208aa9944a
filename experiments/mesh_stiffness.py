"""Time-varying mesh stiffness of the two reference pairs (docs/gear-mesh.md, docs/reference-cases.md).

Plots k_m over two mesh periods for the accessory-gearbox helical pair at
Δa = −50, 0, +50 µm and for the spur rig pair, writes the figure to experiments/out/, and
prints the ISO 6336-1 cross-check table (mean k_m vs c_γα·b) with ε_α and the harmonic
amplitudes at f_m, 2 f_m, 3 f_m.

    python experiments/mesh_stiffness.py
"""

import math
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import jaxgear as jg
from jaxgear.gear.geometry import gear_pair, transverse_contact_ratio
from jaxgear.gear.iso6336 import mesh_stiffness_iso
from jaxgear.gear.stiffness import build_mesh_stiffness, stiffness_fourier
from jaxgear.units import DEG, MM, UM

STEEL = {"E1": 206e9, "nu1": 0.3, "E2": 206e9, "nu2": 0.3}
OUT = os.path.join(os.path.dirname(__file__), "out")


def main():
    agb = gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=70 * MM)
    rig = gear_pair(m_n=2 * MM, alpha_n=20 * DEG, beta=0.0, z1=17, z2=42, b=10 * MM)
    t0 = time.perf_counter()
    s_agb = build_mesh_stiffness(agb, **STEEL)
    s_rig = build_mesh_stiffness(rig, **STEEL)
    t_build = time.perf_counter() - t0

    phases = jnp.linspace(0.0, 2.0, 801)
    curve = lambda st: jax.jit(jax.vmap(lambda p, a: st(p, a), in_axes=(0, None)))
    f_agb, f_rig = curve(s_agb), curve(s_rig)

    os.makedirs(OUT, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for da_um, ls in ((-50, "--"), (0, "-"), (50, ":")):
        k = f_agb(phases, da_um * UM)
        axes[0].plot(phases, k / 1e9, ls, label=f"Δa = {da_um:+d} µm")
    axes[0].set(
        title="AGB helical pair (z 23/57, m_n 4.25, β 15°)",
        xlabel="mesh phase (cycles)", ylabel="k_m (N/µm)",
    )
    axes[0].legend()
    axes[1].plot(phases, f_rig(phases, 0.0) / 1e9, "-", label="Δa = 0")
    axes[1].set(
        title="Rig spur pair (z 17/42, m 2, b 10 mm)",
        xlabel="mesh phase (cycles)", ylabel="k_m (N/µm)",
    )
    axes[1].legend()
    path = os.path.join(OUT, "mesh_stiffness.png")
    fig.savefig(path, dpi=130)

    # run-time cost of one stiffness evaluation (jitted, batched)
    x = jnp.linspace(0.0, 1.0, 10_000)
    timing = {}
    for name, f in (("agb", f_agb), ("rig", f_rig)):
        f(x, 0.0).block_until_ready()
        t0 = time.perf_counter()
        for _ in range(5):
            f(x, 0.0).block_until_ready()
        timing[name] = (time.perf_counter() - t0) / 5 / x.size

    print(f"built both in {t_build:.2f} s; figure: {path}")
    header = (
        f"{'pair':<10}{'da/um':>7}{'eps_a':>8}{'mean k_m N/m':>15}{'ISO c_ga*b N/m':>16}"
        f"{'ratio':>7}{'A_fm N/m':>12}{'A_2fm':>11}{'A_3fm':>11}{'slices':>7}{'pairs':>6}"
        f"{'us/eval':>8}"
    )
    print(header)
    print("-" * len(header))
    rows = [("AGB", s_agb, agb, da) for da in (-50, 0, 50)] + [("rig", s_rig, rig, 0)]
    for name, st, geom, da_um in rows:
        da = da_um * UM
        mean, amps = stiffness_fourier(st, da, 3)
        iso = mesh_stiffness_iso(geom, E=206e9, a_w=geom.a_w + da)
        eps = float(transverse_contact_ratio(geom, geom.a_w + da))
        print(
            f"{name:<10}{da_um:>7d}{eps:>8.4f}{float(mean):>15.4e}{float(iso.k_mean):>16.4e}"
            f"{float(mean) / float(iso.k_mean):>7.3f}{float(amps[0]):>12.3e}"
            f"{float(amps[1]):>11.3e}{float(amps[2]):>11.3e}{st.n_slices:>7d}{st.n_pairs:>6d}"
            f"{timing[name.lower()] * 1e6:>8.2f}"
        )
    # single-pair stiffness per unit face width at the pitch point vs ISO c'
    for name, st, geom in (("AGB", s_agb, agb), ("rig", s_rig, rig)):
        s_C = float(geom.rb1) * math.tan(float(geom.alpha_wt))
        kp = float(st.pair_stiffness_per_width(s_C))
        c_p = float(mesh_stiffness_iso(geom, E=206e9).c_prime)
        print(
            f"{name}: single-pair stiffness at C {kp / 1e9:.2f} N/(mm·µm), "
            f"ISO c' {c_p / 1e9:.2f} N/(mm·µm), ratio {kp / c_p:.3f}"
        )


if __name__ == "__main__":
    # JAX's persistent compilation cache: a second run of the study does not recompile
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    main()
