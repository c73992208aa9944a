"""Build-time assembly: Case -> Gearbox (NumPy/SciPy/scikit-fem; runs once, outside jit).

**Float64.** jaxgear computes in double precision (the mesh deflection is ~1e-6 of the
node coordinates, and the static solve and the fits need the digits). :func:`build` stops with
one line when JAX runs in float32 (``jax_enable_x64`` off) instead of silently building a
float32 model: enable it before building, ``jax.config.update("jax_enable_x64", True)`` or
``JAX_ENABLE_X64=1``. (The `jaxgear` command does it itself.)
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from .case import BoxCasing, Case, CaseError, MatrixCasing, MeshCasing, RigidCasing
from .fe.shaft import condense_shaft, shaft_fe
from .gear import geometry as geo
from .gear.contact import default_n_pairs
from .gear.element import (
    FittedContactLength,
    GearMeshElement,
    GeometricContactLength,
    SliceContactLength,
)
from .gear.mesh import Backlash, HarmonicError, gear_mesh
from .gearbox import Gearbox

__all__ = ["DA_MAX_MODULES", "build", "mesh_flexibility_captured", "ritz_basis"]

#: validity half-range of the centre-distance offset, in normal modules: the run-time mesh
#: stiffness and geometry are fitted over |Δa| ≤ 0.06 m_n (well beyond the static + dynamic
#: offsets of both built-in cases); a state beyond it is reported by the solve
DA_MAX_MODULES = 0.06


def _shaft_origin(case: Case, which: str) -> tuple[float, float, float]:
    shaft = case.driving_shaft if which == "driving" else case.driven_shaft
    if which == "driving":
        return (0.0, 0.0, shaft.z_start)
    a_w = _centre_distance(case)
    g = case.gear_pair.position_angle
    return (a_w * math.cos(g), a_w * math.sin(g), shaft.z_start)


def _geometry(case: Case):
    gp = case.gear_pair
    try:
        return geo.gear_pair(
            m_n=gp.module_n,
            alpha_n=gp.pressure_angle_n,
            beta=gp.helix_angle,
            z1=gp.teeth1,
            z2=gp.teeth2,
            b=gp.face_width,
            x1=gp.profile_shift1,
            x2=gp.profile_shift2,
            ha=gp.addendum,
            hf=gp.dedendum,
            rho_f=gp.root_radius,
            a_w=gp.center_distance if gp.center_distance > 0 else None,
            d_a1=gp.tip_diameter1 or None,
            d_a2=gp.tip_diameter2 or None,
            d_f1=gp.root_diameter1 or None,
            d_f2=gp.root_diameter2 or None,
        )
    except ValueError as e:
        if str(e).startswith("a_w ="):  # name the case-file key the user wrote
            given = (f"center_distance_mm = {gp.center_distance * 1e3:.4g}"
                     if gp.center_distance > 0 else "center_distance_mm = 0 (the standard one)")
            raise CaseError(f"gear_pair.{given}: {e}") from None
        raise CaseError(f"gear_pair: {e}") from None


def _centre_distance(case: Case) -> float:
    return float(_geometry(case).a_w)


def _build_shaft(case: Case, which: str):
    shaft = case.driving_shaft if which == "driving" else case.driven_shaft
    mat = shaft.material
    segs = [(s.length, s.d_outer, s.d_inner) for s in shaft.segments]
    req = [n.z for n in shaft.nodes] + [d.z for d in shaft.disks]
    try:
        fe = shaft_fe(segs, mat.E, mat.nu, mat.rho, required_z=req,
                      max_element_length=shaft.element_length)
        return condense_shaft(
            fe,
            [(n.name, n.kind, n.z) for n in shaft.nodes],
            [(d.name, d.z, d.mass, d.Id, d.Ip) for d in shaft.disks],
            name=which,
            origin=_shaft_origin(case, which),
        )
    except ValueError as e:
        raise CaseError(f"{which}_shaft: {e}") from None


def _with_modulus(sub, E: float):
    """The substructure with its material's modulus as its one stiffness parameter."""
    return dataclasses.replace(sub, E=jnp.asarray(E), E_ref=E)


def _bore_centres(case: Case, shafts) -> list[tuple[float, float, float]]:
    out = []
    for b in case.bearings:
        s = shafts[0] if b.shaft == "driving" else shafts[1]
        out.append(tuple(float(v) for v in np.asarray(s.node_positions[s.node_index(b.shaft_node)])))
    return out


def _build_casing(case: Case, shafts, cache_dir):
    from .fe import casing as fc

    c = case.casing
    if isinstance(c, RigidCasing):
        return None  # every bearing to rigid ground: no casing DOFs
    names = tuple(b.casing_node for b in case.bearings)
    try:
        if isinstance(c, BoxCasing):
            return _with_modulus(fc.build_box_casing(
                center=c.center,
                size=c.size,
                wall=c.wall,
                end_wall=c.end_wall,
                bore_centers=_bore_centres(case, shafts),
                bore_radii=c.bore_radii,
                bore_names=names,
                measurement_point=c.measurement_point,
                foot_size=(c.foot_size, c.foot_size),
                E=c.material.E,
                nu=c.material.nu,
                rho=c.material.rho,
                mesh_size=c.mesh_size,
                cache_dir=cache_dir,
            ), c.material.E)
        if isinstance(c, MatrixCasing):
            pos = np.asarray(c.node_positions).reshape(-1, 3)
            nodes = [(n, k, tuple(p)) for n, k, p in zip(c.node_names, c.node_kinds, pos)]
            return fc.casing_from_matrices(c.K_path, c.M_path, nodes)
        if isinstance(c, MeshCasing):
            return _with_modulus(fc.casing_from_mesh(
                c.path,
                bore_node_sets=dict(zip(names, c.bore_node_sets)),
                measurement_node_set=c.measurement_node_set,
                fixed_node_set=c.fixed_node_set,
                E=c.material.E,
                nu=c.material.nu,
                rho=c.material.rho,
            ), c.material.E)
    except ValueError as e:
        raise CaseError(f"casing: {e}") from None
    raise CaseError(f"casing: unsupported casing type {type(c).__name__}")


def _shaft_diameter_at_gear(shaft) -> float:
    """Outer diameter of the shaft segment under the gear-mesh node, m."""
    z = next(n.z for n in shaft.nodes if n.kind == "gear_mesh")
    end = 0.0
    for s in shaft.segments:
        end += s.length
        if z < end:
            return s.d_outer
    return shaft.segments[-1].d_outer


def _bore_radii(case: Case, geom) -> tuple[float, float]:
    """Gear-body inner radii for the tooth stiffness: the case's bores, by default the shaft's
    outer diameter at the gear (the gear body ends where the shaft begins)."""
    gp = case.gear_pair
    out = []
    for k, d, shaft in ((1, gp.bore_diameter1, case.driving_shaft),
                        (2, gp.bore_diameter2, case.driven_shaft)):
        rf = float(geom.rf1 if k == 1 else geom.rf2)
        given = d > 0
        d = d if given else _shaft_diameter_at_gear(shaft)
        if not 0.5 * d < rf:
            what = f"bore_diameter{k}_mm = {d * 1e3:.4g}" if given else (
                f"bore_diameter{k}_mm = 0 (the {shaft.name} shaft's outer diameter at the gear, "
                f"{d * 1e3:.4g} mm)")
            raise CaseError(
                f"gear_pair.{what}: the bore must be smaller than the root diameter "
                f"{2e3 * rf:.4g} mm"
            )
        out.append(0.5 * d)
    return out[0], out[1]


def _build_mesh(case: Case, geom, shafts, da_max: float):
    from .gear.iso6336 import mesh_stiffness_iso
    from .gear.mesh import HarmonicMeshStiffness
    from .gear.stiffness import build_mesh_stiffness, fit_error, fit_fourier_stiffness

    gp = case.gear_pair
    mat = gp.material
    if gp.stiffness_model == "iso6336":
        k = float(mesh_stiffness_iso(geom, E=mat.E).k_mean)
        stiff = HarmonicMeshStiffness(k, jnp.zeros(0), jnp.zeros(0))
    else:
        r_int = _bore_radii(case, geom)
        exact = build_mesh_stiffness(
            geom, E1=mat.E, nu1=mat.nu, E2=mat.E, nu2=mat.nu,
            n_slices=gp.n_slices if float(geom.beta) != 0.0 else 1,
            smoothing=gp.contact_smoothing if gp.contact_smoothing > 0 else None,
            r_int1=r_int[0], r_int2=r_int[1],
        )
        # the run-time form: a fitted Fourier × Chebyshev series (see FourierMeshStiffness)
        # (fitted over |Δa| ≤ 0.06 m_n: well beyond the static + dynamic offsets of both cases)
        stiff = fit_fourier_stiffness(exact, da_max=da_max)
        err = fit_error(stiff)
        if err > 1e-3:
            raise CaseError(
                f"gear_pair.contact_smoothing = {gp.contact_smoothing!r} m: the run-time fit of "
                f"the mesh stiffness is off by {err:.1e} of its mean (limit 1e-3); use a wider "
                f"entry/exit smoothing (e.g. 5 % of the base pitch, {0.05 * float(geom.p_bt):.2e} m)"
            )
    n_h = len(gp.te_amplitudes)
    phases = gp.te_phases if gp.te_phases else (0.0,) * n_h
    error = HarmonicError(
        amplitudes=jnp.asarray(gp.te_amplitudes, dtype=float).reshape(n_h),
        phases=jnp.asarray(phases, dtype=float).reshape(n_h),
        runout1=gp.runout1,
        runout2=gp.runout2,
    )
    alpha_wt = float(geo.operating_pressure_angle(geom))
    # The case's runout is the once-per-rev TE amplitude on the flank normal, e_k = E_k cos β_b
    # for a centre eccentricity E_k; the same eccentricity moves the local centre distance by
    # E_k and so the half gap by E_k sin α_wt cos β_b = e_k sin α_wt (phase offsets ignored).
    sgap = math.sin(alpha_wt)
    b0 = 0.5 * gp.backlash
    backlash = Backlash(b0=b0, runout1=min(gp.runout1 * sgap, 0.45 * b0),
                        runout2=min(gp.runout2 * sgap, 0.45 * b0))
    Ip = []
    for s in shafts:
        # rigid rotation inertia about the axis: sum of the θz block of the condensed mass
        i = np.arange(5, 6 * len(s.node_names), 6)
        Ip.append(float(np.sum(np.asarray(s.M)[np.ix_(i, i)])))
    eps = gp.backlash_smoothing if gp.backlash_smoothing > 0 else None
    return gear_mesh(
        geom,
        stiff,
        omega1=case.operating.speed,
        gamma=gp.position_angle,
        flank=1,
        error=error,
        backlash=backlash,
        eps=eps,
        zeta=gp.damping_ratio,
        I1=Ip[0],
        I2=Ip[1],
    ), Ip


def build(case: Case, *, cache_dir: str | pathlib.Path | None = None) -> Gearbox:
    """Build the condensed gearbox model of `case` (NumPy/SciPy/scikit-fem, runs once).

    **Arguments:**

    - `case`: a :class:`jaxgear.Case`.
    - `cache_dir`: where the condensed casing is cached (default `$JAXGEAR_CACHE` or
      `~/.cache/jaxgear`).

    **Returns:** a :class:`jaxgear.Gearbox` (its `case` field is `case`).

    **Raises:** :class:`jaxgear.CaseError` naming the field and value for a case that cannot
    be built; `RuntimeError` when JAX runs in float32 (module docstring).
    """
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "jaxgear.build: JAX is in float32 mode; jaxgear needs float64: call "
            "jax.config.update('jax_enable_x64', True) (or set JAX_ENABLE_X64=1) before building"
        )
    if not isinstance(case, Case):
        raise CaseError(f"build: expected a jaxgear.Case, got {type(case).__name__}")
    geom = _geometry(case)
    shafts = (_with_modulus(_build_shaft(case, "driving"), case.driving_shaft.material.E),
              _with_modulus(_build_shaft(case, "driven"), case.driven_shaft.material.E))
    casing = _build_casing(case, shafts, cache_dir)
    subs = shafts if casing is None else (shafts[0], shafts[1], casing)
    offsets = tuple(int(v) for v in np.cumsum([0] + [s.n_dof for s in subs])[:-1])

    def gdofs(sub_i, node):
        s = subs[sub_i]
        return tuple(int(offsets[sub_i] + d) for d in s.dofs(node))

    bearings = []
    for b in case.bearings:
        si = 0 if b.shaft == "driving" else 1
        if casing is None:
            casing_dofs = None
        elif b.casing_node not in casing.node_names:
            raise CaseError(f"bearing {b.name!r}: casing has no node {b.casing_node!r}; "
                            f"casing nodes are {casing.node_names}")
        else:
            casing_dofs = gdofs(2, b.casing_node)
        bearings.append(b.element(shaft_dofs=gdofs(si, b.shaft_node), casing_dofs=casing_dofs))
    s1, s2 = case.driving_shaft, case.driven_shaft
    mesh_dofs = gdofs(0, s1.node("gear_mesh").name) + gdofs(1, s2.node("gear_mesh").name)
    input_dofs = gdofs(0, s1.node("power_input").name)
    output_dofs = gdofs(1, s2.node("power_output").name)
    if casing is None:
        meas_dofs = None
    else:
        meas = [n for n, k in zip(casing.node_names, casing.node_kinds) if k == "measurement"]
        if not meas:
            raise CaseError("casing: no condensation node of kind 'measurement'")
        meas_dofs = gdofs(2, meas[0])

    da_max = DA_MAX_MODULES * case.gear_pair.module_n
    mesh, Ip = _build_mesh(case, geom, shafts, da_max)
    mat = case.gear_pair.material
    if case.gear_pair.stiffness_model == "iso6336":
        contact = GeometricContactLength(geom, default_n_pairs(geom))
    else:
        from .gear.stiffness import fit_fourier_stiffness

        # the contact length of the sliced model's own contacts, fitted like the stiffness
        contact = FittedContactLength(fit_fourier_stiffness(
            SliceContactLength(mesh.stiffness.exact), da_max=da_max))
    op = case.operating
    z1, z2 = case.gear_pair.teeth1, case.gear_pair.teeth2
    omega1 = op.speed
    # load coupling damping from its damping ratio and the driven line's inertia (with the
    # pinion line reflected through the ratio)
    J_out = Ip[1] + Ip[0] * (z2 / z1) ** 2
    c_load = 2.0 * op.load_damping_ratio * math.sqrt(op.load_stiffness * J_out)
    f1 = omega1 / (2 * math.pi)
    st = case.settings
    prelim = Gearbox(
        substructures=subs,
        offsets=offsets,
        bearings=tuple(bearings),
        # the gear material's modulus is stored once, in the mesh element (stiffness, damping
        # and contact stress follow it)
        mesh=GearMeshElement(dataclasses.replace(mesh, E=jnp.asarray(mat.E), E_ref=mat.E),
                             nu1=jnp.asarray(mat.nu), nu2=jnp.asarray(mat.nu), contact=contact,
                             da_max=jnp.asarray(da_max)),
        mesh_dofs=mesh_dofs,
        input_dof=input_dofs[5],
        output_dof=output_dofs[5],
        measurement_dofs=meas_dofs,
        node_dofs={"power_input": input_dofs, "power_output": output_dofs},
        power=jnp.asarray(op.power),
        load_stiffness=jnp.asarray(op.load_stiffness),
        load_damping=jnp.asarray(c_load),
        teeth=(int(z1), int(z2)),
        modal_damping_ratio=jnp.asarray(st.modal_damping_ratio),
        basis=jnp.zeros((1, 1)),
        basis_omega=jnp.zeros(1),
        f_mesh=z1 * f1,
        f_shaft1=f1,
        f_shaft2=f1 * z1 / z2,
        settings=st,
        name=case.name,
        case=case,
    )
    basis, omega = ritz_basis(prelim, st.cutoff_frequency)
    return dataclasses.replace(prelim, basis=jnp.asarray(basis), basis_omega=jnp.asarray(omega))


def _linear_system(model: Gearbox):
    M = np.array(model.mass_matrix())
    K = np.array(model.stiffness_matrix())
    md = np.asarray(model.mesh_dofs)
    K[np.ix_(md, md)] += np.asarray(model.mesh.mesh.linearised_stiffness(0.0))
    return 0.5 * (K + K.T), 0.5 * (M + M.T)


def ritz_basis(
    model: Gearbox, cutoff_hz: float, *, mesh_energy: float = 0.02, max_factor: float = 4.0
) -> tuple[np.ndarray, np.ndarray]:
    """Mass-normalised undamped modes of the linear system with the mean mesh stiffness.

    Keeps every mode below `cutoff_hz` (at least 6), and also every mode up to
    `max_factor × cutoff_hz` that stores at least `mesh_energy` of its strain energy in the
    mesh spring (`k̄ (Vᵀφ)² / ω²`): the mesh modes carry the dynamic transmission error and
    must not be cut off even for small, stiff gearboxes (the rig's mesh mode is near 9 kHz).
    Then adds the static mesh correction vector (see the code). Returns `(Φ, ω)`, Φ of shape
    (n, m), mass-normalised, ω ascending.
    """
    K, M = _linear_system(model)
    lam, vec = scipy.linalg.eigh(K, M)
    if lam[0] <= 0:
        raise CaseError(
            f"build: the assembled linear system is not positive definite (lowest eigenvalue "
            f"{lam[0]:.3e}); check that every shaft is held by bearings and the casing is fixed"
        )
    w = np.sqrt(lam)
    f = w / (2 * np.pi)
    frac = _mesh_energy_fraction(model, vec, w)
    keep = (f <= cutoff_hz) | ((frac >= mesh_energy) & (f <= max_factor * cutoff_hz))
    keep[:6] = True
    Phi = vec[:, keep]
    # Static mesh correction (modal truncation augmentation): add the static shape of a unit
    # mesh force, ψ = K⁻¹V, M-orthogonalised against the kept modes, and re-diagonalise, so
    # that the basis holds the full quasi-static mesh compliance (Vᵀ K⁻¹ V) whatever the
    # cut-off. It adds one Ritz vector near the residual mesh frequency.
    md = np.asarray(model.mesh_dofs)
    Vf = np.zeros(K.shape[0])
    Vf[md] = np.asarray(model.mesh.mesh.projection(0.0))
    psi = np.linalg.solve(K, Vf)
    psi = psi - Phi @ (Phi.T @ (M @ psi))
    nrm = np.sqrt(psi @ M @ psi)
    if nrm > 1e-12 * np.sqrt((np.linalg.solve(K, Vf)) @ M @ np.linalg.solve(K, Vf)):
        B = np.concatenate([Phi, (psi / nrm)[:, None]], axis=1)
        lam_r, X = scipy.linalg.eigh(B.T @ K @ B, B.T @ M @ B)
        Phi, w_keep = B @ X, np.sqrt(lam_r)
    else:
        w_keep = w[keep]
    return Phi, w_keep


def _mesh_energy_fraction(model: Gearbox, vec: np.ndarray, w: np.ndarray) -> np.ndarray:
    md = np.asarray(model.mesh_dofs)
    V = np.asarray(model.mesh.mesh.projection(0.0))
    kbar = float(model.mesh.mesh.stiffness.mean(0.0))
    return kbar * (V @ vec[md, :]) ** 2 / w**2


def mesh_flexibility_captured(model: Gearbox) -> float:
    """Fraction of the static mesh-direction flexibility `Vᵀ K⁻¹ V` that the basis represents.

    `Σ_kept (Vᵀφ_i)²/ω_i²` over `Vᵀ K⁻¹ V` (K with the mean mesh stiffness); 1 means the
    quasi-static mesh compliance is fully in the basis.
    """
    K, _ = _linear_system(model)
    md = np.asarray(model.mesh_dofs)
    V = np.zeros(K.shape[0])
    V[md] = np.asarray(model.mesh.mesh.projection(0.0))
    full = V @ np.linalg.solve(K, V)
    Phi = np.asarray(model.basis)
    w = np.asarray(model.basis_omega)
    return float(np.sum((V @ Phi) ** 2 / w**2) / full)
