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

from .basis import mesh_flexibility_captured, ritz_basis
from .case import Case, CaseError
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
from .train import Train

__all__ = ["DA_MAX_MODULES", "build", "build_train", "mesh_flexibility_captured", "ritz_basis"]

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
    return _pair_geometry(case.gear_pair, "gear_pair")


def _pair_geometry(gp, where: str):
    """The ISO 21771 geometry of the gear pair `gp` (errors name it as `where`)."""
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
            raise CaseError(f"{where}.{given}: {e}") from None
        raise CaseError(f"{where}: {e}") from None


def _centre_distance(case: Case) -> float:
    return float(_geometry(case).a_w)


def _build_shaft(case: Case, which: str):
    shaft = case.driving_shaft if which == "driving" else case.driven_shaft
    return _condense(shaft, which, _shaft_origin(case, which), f"{which}_shaft")


def _condense(shaft, name: str, origin, where: str):
    """The condensed substructure of the case shaft `shaft` (its start at `origin`, m)."""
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
            name=name,
            origin=origin,
        )
    except ValueError as e:
        raise CaseError(f"{where}: {e}") from None


def _with_modulus(sub, E: float):
    """The substructure with its material's modulus as its one stiffness parameter."""
    return sub.with_modulus(E)


def _bore_centres(case: Case, shafts) -> list[tuple[float, float, float]]:
    out = []
    for b in case.bearings:
        s = shafts[0] if b.shaft == "driving" else shafts[1]
        out.append(tuple(float(v) for v in np.asarray(s.node_positions[s.node_index(b.shaft_node)])))
    return out


def _build_casing(case: Case, shafts, cache_dir):
    """The condensed casing the case's casing spec asks for (one registry:
    `jaxgear.fe.casing.casing_superelement`), or None for rigid ground."""
    from .fe.casing import casing_superelement

    # a spec type without a registered builder raises TypeError naming it (the registry's)
    try:
        return casing_superelement(case.casing, bore_centers=_bore_centres(case, shafts),
                                   bore_names=tuple(b.casing_node for b in case.bearings),
                                   cache_dir=cache_dir)
    except ValueError as e:
        raise CaseError(f"casing: {e}") from None


def _shaft_diameter_at_gear(shaft, z: float | None = None) -> float:
    """Outer diameter of the shaft segment under the gear (at axial position `z`; default:
    the first gear-mesh node), m."""
    if z is None:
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
    return _pair_bore_radii(case.gear_pair, geom, (case.driving_shaft, None),
                            (case.driven_shaft, None), "gear_pair")


def _pair_bore_radii(gp, geom, at1, at2, where: str) -> tuple[float, float]:
    """`_bore_radii` of the pair `gp` whose gears sit on the shafts `at1 = (shaft, z)`, `at2`
    (z: the gear's axial position, None: the shaft's first gear-mesh node)."""
    out = []
    for k, d, (shaft, z) in ((1, gp.bore_diameter1, at1), (2, gp.bore_diameter2, at2)):
        rf = float(geom.rf1 if k == 1 else geom.rf2)
        given = d > 0
        d = d if given else _shaft_diameter_at_gear(shaft, z)
        if not 0.5 * d < rf:
            what = f"bore_diameter{k}_mm = {d * 1e3:.4g}" if given else (
                f"bore_diameter{k}_mm = 0 (the {shaft.name} shaft's outer diameter at the gear, "
                f"{d * 1e3:.4g} mm)")
            raise CaseError(
                f"{where}.{what}: the bore must be smaller than the root diameter "
                f"{2e3 * rf:.4g} mm"
            )
        out.append(0.5 * d)
    return out[0], out[1]


def _polar_inertia(sub) -> float:
    """Rigid rotation inertia of a condensed shaft about its axis (sum of the θz block of its
    condensed mass), kg m²."""
    i = np.arange(5, 6 * len(sub.node_names), 6)
    return float(np.sum(np.asarray(sub.M)[np.ix_(i, i)]))


def _build_mesh(case: Case, geom, shafts, da_max: float):
    Ip = [_polar_inertia(s) for s in shafts]
    r_int = None if case.gear_pair.stiffness_model == "iso6336" else _bore_radii(case, geom)
    mesh = _pair_mesh(case.gear_pair, geom, r_int, omega1=case.operating.speed,
                      gamma=case.gear_pair.position_angle, flank=1, I1=Ip[0], I2=Ip[1],
                      da_max=da_max, where="gear_pair")
    return mesh, Ip


def _pair_mesh(gp, geom, r_int, *, omega1, gamma, flank, I1, I2, da_max, where, phase0=0.0):
    """The reference mesh element (`jaxgear.gear.mesh.gear_mesh`) of the pair `gp`: its fitted
    stiffness (`r_int`: gear-body bore radii, unused by ISO 6336), TE, runout and backlash;
    `phase0`: its mesh phase at t = 0, cycles (a gear train's mesh phasing: the TE's mesh
    harmonics k are shifted by 2πk·phase0 with it)."""
    from .gear.iso6336 import mesh_stiffness_iso
    from .gear.mesh import HarmonicMeshStiffness
    from .gear.stiffness import build_mesh_stiffness, fit_error, fit_fourier_stiffness

    mat = gp.material
    if gp.stiffness_model == "iso6336":
        k = float(mesh_stiffness_iso(geom, E=mat.E).k_mean)
        stiff = HarmonicMeshStiffness(k, jnp.zeros(0), jnp.zeros(0))
    else:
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
                f"{where}.contact_smoothing = {gp.contact_smoothing!r} m: the run-time fit of "
                f"the mesh stiffness is off by {err:.1e} of its mean (limit 1e-3); use a wider "
                f"entry/exit smoothing (e.g. 5 % of the base pitch, {0.05 * float(geom.p_bt):.2e} m)"
            )
    n_h = len(gp.te_amplitudes)
    phases = gp.te_phases if gp.te_phases else (0.0,) * n_h
    if phase0:
        phases = tuple(p + 2.0 * math.pi * (k + 1) * phase0 for k, p in enumerate(phases))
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
    eps = gp.backlash_smoothing if gp.backlash_smoothing > 0 else None
    mesh = gear_mesh(
        geom,
        stiff,
        omega1=omega1,
        gamma=gamma,
        flank=flank,
        error=error,
        backlash=backlash,
        eps=eps,
        zeta=gp.damping_ratio,
        I1=I1,
        I2=I2,
    )
    return dataclasses.replace(mesh, phase0=float(phase0)) if phase0 else mesh


def _mesh_element(gp, geom, mesh, da_max: float) -> GearMeshElement:
    """The gearbox's mesh element of the pair `gp` around the reference element `mesh`."""
    mat = gp.material
    if gp.stiffness_model == "iso6336":
        contact = GeometricContactLength(geom, default_n_pairs(geom))
    else:
        from .gear.stiffness import fit_fourier_stiffness

        # the contact length of the sliced model's own contacts, fitted like the stiffness
        contact = FittedContactLength(fit_fourier_stiffness(
            SliceContactLength(mesh.stiffness.exact), da_max=da_max))
    # the gear material's modulus is stored once, in the mesh element (stiffness, damping
    # and contact stress follow it)
    return GearMeshElement(dataclasses.replace(mesh, E=jnp.asarray(mat.E), E_ref=mat.E),
                           nu1=jnp.asarray(mat.nu), nu2=jnp.asarray(mat.nu), contact=contact,
                           da_max=jnp.asarray(da_max))


def build(case: Case | Train, *, cache_dir: str | pathlib.Path | None = None) -> Gearbox:
    """Build the condensed gearbox model of `case` (NumPy/SciPy/scikit-fem, runs once).

    **Arguments:**

    - `case`: a :class:`jaxgear.Case` (or a :class:`jaxgear.Train`: then
      :func:`jaxgear.build_train`).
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
    if isinstance(case, Train):  # a gear train (docs/gear-trains.md)
        return build_train(case, cache_dir=cache_dir)
    if not isinstance(case, Case):
        raise CaseError(f"build: expected a jaxgear.Case or jaxgear.Train, got "
                        f"{type(case).__name__}")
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
    op = case.operating
    z1, z2 = case.gear_pair.teeth1, case.gear_pair.teeth2
    omega1 = op.speed
    # bearings that need their shaft's speed (a rolling bearing's cage speed, docs/bearings.md)
    spin = {"driving": omega1, "driven": -omega1 * z1 / z2}
    bearings = [el.with_shaft_speed(spin[b.shaft]) for b, el in zip(case.bearings, bearings)]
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
        mesh=_mesh_element(case.gear_pair, geom, mesh, da_max),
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


def build_train(train: Train, *, cache_dir: str | pathlib.Path | None = None) -> Gearbox:
    """Build the condensed model of a gear train: a :class:`jaxgear.Gearbox` holding every
    shaft (in the train's order, then the casing) and every mesh (docs/gear-trains.md).

    The first mesh is the model's `mesh` (it carries `speed` and `f_mesh`); the others are
    `extra_meshes`, each a mesh element on its own 12 DOFs, evaluated by the same loop over
    nonlinear elements; the static equilibrium solves all meshes together, and the Ritz
    basis holds a static correction vector per mesh. For a one-mesh train the model equals
    `jaxgear.build` of the case (tests/test_train_assembly.py).

    **Returns:** the `Gearbox`; its `case` is `train`.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np


    if not jax.config.jax_enable_x64:
        raise RuntimeError("jaxgear.build_train: JAX is in float32 mode; jaxgear needs float64: "
                           "call jax.config.update('jax_enable_x64', True) before building")
    if not isinstance(train, Train):
        raise CaseError(f"build_train: expected a jaxgear.train.Train, got {type(train).__name__}")
    geoms = [_pair_geometry(m.pair, f"meshes[{k}].pair") for k, m in enumerate(train.meshes)]
    lay = train.layout(tuple(float(g.a_w) for g in geoms))
    phases = train.mesh_phases(tuple(float(g.a_w) for g in geoms))
    shafts = tuple(
        _with_modulus(_condense(s, s.name, (*lay.positions[i], s.z_start), f"shafts[{i}]"),
                        s.material.E)
        for i, s in enumerate(train.shafts))
    names = [s.name for s in train.shafts]
    bore = []
    for b in train.bearings:
        s = shafts[names.index(b.shaft)]
        bore.append(tuple(float(v) for v in np.asarray(s.node_positions[s.node_index(b.shaft_node)])))
    from .fe.casing import casing_superelement

    try:
        casing = casing_superelement(train.casing, bore_centers=bore,
                                     bore_names=tuple(b.casing_node for b in train.bearings),
                                     cache_dir=cache_dir)
    except ValueError as e:
        raise CaseError(f"casing: {e}") from None
    subs = shafts if casing is None else (*shafts, casing)
    offsets = tuple(int(v) for v in np.cumsum([0] + [s.n_dof for s in subs])[:-1])
    n_sh = len(shafts)

    def gdofs(sub_i, node):
        return tuple(int(offsets[sub_i] + d) for d in subs[sub_i].dofs(node))

    op = train.operating
    omega = op.speed
    spin = [omega * r for r in lay.ratios]
    bearings = []
    for b in train.bearings:
        if casing is None:
            casing_dofs = None
        elif b.casing_node not in casing.node_names:
            raise CaseError(f"bearing {b.name!r}: casing has no node {b.casing_node!r}; "
                            f"casing nodes are {casing.node_names}")
        else:
            casing_dofs = gdofs(n_sh, b.casing_node)
        si = names.index(b.shaft)
        el = b.element(shaft_dofs=gdofs(si, b.shaft_node), casing_dofs=casing_dofs)
        bearings.append(el.with_shaft_speed(spin[si]))
    Ip = [_polar_inertia(s) for s in shafts]
    elements, dofs = [], []
    for k, (m, geom) in enumerate(zip(train.meshes, geoms)):
        ia, ib = lay.mesh_shafts[k]
        (_, ga), (_, gb) = train.gear(m.gear_a), train.gear(m.gear_b)
        sa, sb = train.shafts[ia], train.shafts[ib]
        za = next(n.z for n in sa.nodes if n.name == ga.node)
        zb = next(n.z for n in sb.nodes if n.name == gb.node)
        where = f"meshes[{k}].pair"
        gp = m.pair
        da_max = DA_MAX_MODULES * gp.module_n
        r_int = (None if gp.stiffness_model == "iso6336" else
                 _pair_bore_radii(gp, geom, (sa, za), (sb, zb), where))
        # the driving gear's torque is along its spin: the drive flank of a gear turning
        # about −z is the element's reverse flank (docs/gear-trains.md#flanks)
        mesh = _pair_mesh(gp, geom, r_int, omega1=spin[ia], gamma=gp.position_angle,
                            flank=1 if lay.ratios[ia] > 0 else -1, I1=Ip[ia], I2=Ip[ib],
                            da_max=da_max, where=where, phase0=phases[k])
        elements.append(_mesh_element(gp, geom, mesh, da_max))
        dofs.append(gdofs(ia, ga.node) + gdofs(ib, gb.node))
    i_in = names.index(train.input_shaft)
    input_dofs = gdofs(i_in, train.shafts[i_in].node("power_input").name)

    def out_dofs(o):
        s = train.shafts[names.index(o.shaft)]
        return gdofs(names.index(o.shaft), o.node or s.node("power_output").name)

    reac = train.reaction_output
    i_out = names.index(reac.shaft)
    output_dofs = out_dofs(reac)
    loads = [o for o in train.outputs if o is not reac]
    if casing is None:
        meas_dofs = None
    else:
        meas = [n for n, k in zip(casing.node_names, casing.node_kinds) if k == "measurement"]
        if not meas:
            raise CaseError("casing: no condensation node of kind 'measurement'")
        meas_dofs = gdofs(n_sh, meas[0])
    # load coupling damping from its damping ratio and the whole train's inertia reflected to
    # the reaction output's shaft
    r_out = lay.ratios[i_out]
    J_out = Ip[i_out] + sum(Ip[i] * (1.0 / (r_out / lay.ratios[i])) ** 2
                            for i in range(n_sh) if i != i_out)
    c_load = 2.0 * op.load_damping_ratio * math.sqrt(op.load_stiffness * J_out)
    z1, z2 = train.meshes[0].pair.teeth1, train.meshes[0].pair.teeth2
    f1 = omega / (2 * math.pi)
    st = train.settings
    prelim = Gearbox(
        substructures=subs,
        offsets=offsets,
        bearings=tuple(bearings),
        mesh=elements[0],
        mesh_dofs=dofs[0],
        input_dof=input_dofs[5],
        output_dof=output_dofs[5],
        measurement_dofs=meas_dofs,
        node_dofs={"power_input": input_dofs, "power_output": output_dofs,
                   **{f"output_{o.name}": out_dofs(o) for o in train.outputs}},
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
        name=train.name,
        case=train,
        extra_meshes=tuple(elements[1:]) or None,
        extra_mesh_dofs=tuple(dofs[1:]),
        mesh_names=tuple(m.name for m in train.meshes),
        mesh_frequencies=tuple(
            m.pair.teeth1 * abs(omega * lay.ratios[lay.mesh_shafts[k][0]]) / (2 * math.pi)
            for k, m in enumerate(train.meshes)),
        shaft_ratios=tuple(lay.ratios),
        mesh_speed_ratios=tuple(lay.ratios[a] for a, _ in lay.mesh_shafts),
        load_dofs=tuple(out_dofs(o)[5] for o in loads),
        load_ratios=tuple(lay.ratios[names.index(o.shaft)] for o in loads),
        load_powers=jnp.asarray([o.power for o in loads]) if loads else None,
    )
    basis, w = ritz_basis(prelim, st.cutoff_frequency)
    return dataclasses.replace(prelim, basis=jnp.asarray(basis), basis_omega=jnp.asarray(w))
