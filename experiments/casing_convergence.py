"""Accessory-gearbox casing: build/condensation time, cached rebuild, seat-stiffness convergence.

Box 0.30 × 0.22 × 0.16 m centred at (0.088, 0, 0.08) m; side walls 8 mm, end walls 12 mm;
pinion bores (r = 31 mm) at (0, 0, 6 mm) and (0, 0, 154 mm), wheel bores (r = 50 mm) at
(0.176, 0, 6 mm) and (0.176, 0, 154 mm); feet 40 × 40 mm at the bottom corners; aluminium
E = 71 GPa, ν = 0.33, ρ = 2800 kg/m³; measurement node on the input-end wall above bore 1.

Run: ``python experiments/casing_convergence.py [mesh_size ...]`` (default: 0.03 0.02 0.015 and
the library default). Prints DOF counts, wall times, the radial seat stiffness
1 / (K*⁻¹)_xx, 1 / (K*⁻¹)_yy of every bore (N/m) and the first condensed natural frequency.
"""

import sys
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np
import scipy.linalg

import jaxgear as jg
from jaxgear.fe import casing as C

AGB = {
    "center": (0.088, 0.0, 0.08),
    "size": (0.30, 0.22, 0.16),
    "wall": 0.008,
    "end_wall": 0.012,
    "bore_centers": [
        (0.0, 0.0, 0.006),
        (0.0, 0.0, 0.154),
        (0.176, 0.0, 0.006),
        (0.176, 0.0, 0.154),
    ],
    "bore_radii": [0.031, 0.031, 0.050, 0.050],
    "bore_names": ["bearing1", "bearing2", "bearing3", "bearing4"],
    "measurement_point": (0.0, 0.05, 0.0),
    "foot_size": (0.04, 0.04),
    "E": 71e9,
    "nu": 0.33,
    "rho": 2800.0,
}


def main(sizes):
    default = C.build_box_casing.__kwdefaults__["mesh_size"]
    print(f"library default mesh_size = {default} m")
    with tempfile.TemporaryDirectory() as tmp:
        for h in sizes:
            bm = C.box_casing_mesh(
                **{
                    k: AGB[k]
                    for k in (
                        "center",
                        "size",
                        "wall",
                        "end_wall",
                        "bore_centers",
                        "bore_radii",
                        "foot_size",
                    )
                },
                mesh_size=h,
            )
            ndof = 3 * C.assemble_solid(bm.mesh, E=71e9, nu=0.33, rho=2800.0).points.shape[0]
            t0 = time.perf_counter()
            sub = C.build_box_casing(**AGB, mesh_size=h, cache_dir=tmp)
            t1 = time.perf_counter()
            sub2 = C.build_box_casing(**AGB, mesh_size=h, cache_dir=tmp)
            t2 = time.perf_counter()
            assert np.array_equal(np.asarray(sub.K), np.asarray(sub2.K))
            F = np.diag(np.linalg.inv(np.asarray(sub.K)))
            k = [(1 / F[6 * i], 1 / F[6 * i + 1]) for i in range(4)]
            f1 = np.sqrt(
                scipy.linalg.eigh(np.asarray(sub.K), np.asarray(sub.M), eigvals_only=True)[0]
            ) / (2 * np.pi)
            print(
                f"h={h:.3f} m: {bm.mesh.nelements} hex27, {ndof} FE DOFs -> {sub.n_dof} condensed DOFs; "
                f"build+condense {t1 - t0:.1f} s, cached {t2 - t1:.3f} s; first condensed mode {f1:.0f} Hz"
            )
            for name, (kx, ky) in zip(AGB["bore_names"], k):
                print(f"    {name}: k_x = {kx:.4e} N/m, k_y = {ky:.4e} N/m")


if __name__ == "__main__":
    # JAX's persistent compilation cache: a second run of the study does not recompile
    jg.io.enable_compilation_cache()  # the same cache as the jaxgear command
    args = [float(a) for a in sys.argv[1:]]
    main(args or [0.03, 0.02, 0.015, C.build_box_casing.__kwdefaults__["mesh_size"]])
