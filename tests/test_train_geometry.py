"""Shaft geometry on a gear train (jaxgear/geometry.py, jaxgear/design.py on a jaxgear.Train).

The built-in accessory train (input → idler → pad) with its meshes on the ISO 6336 constant
stiffness for a fast build (shafts, bearings, layout and operating point unchanged), on rigid
ground.

Fast tier: the geometry parameter names of a train (by shaft, bearing number and name, gear
name; selectors), and the one-line refusals (unknown names, a gear on another shaft, an
impossible geometry, bounds that exclude the baseline, a constraint on an unknown shaft).
Slow tier: the JAX rebuild of every shaft at the nominal geometry equals the build (full
mass and stiffness matrices, mesh and load damping, Ritz basis) to 1e-10, and a perturbed
geometry equals `jaxgear.build` of the modified Train; the gradient of per-mesh and by-name
per-bearing metrics with respect to an idler-shaft diameter and an idler bearing's position
against central differences of full rebuilds (`jaxgear.build` of the modified Train) and
re-simulations; the shaft-design objective on the train (stress, frequency margin per named
shaft, the mass of a set of shafts) against hand values.
"""

import dataclasses
import math

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxgear as jg
from jaxgear import geometry as geo
from jaxgear import sensitivity as sens

#: a constant solver step (as tests/test_train_gradients.py), one mesh period after 1 ms
SETTINGS = {"duration": 1 / 575.0, "transient": 0.001, "sample_rate": 25600.0,
            "stepsize_controller": dfx.ConstantStepSize()}
MEANS = ("bearing_idler_front_radial_mean", "bearing_idler_rear_radial_mean",
         "bearing_pad_front_radial_mean", "bearing_input_rear_radial_mean",
         "mesh_input_idler_center_distance_offset_mean",
         "mesh_idler_pad_center_distance_offset_mean")
FLUCT = ("mesh_input_idler_dte_rms", "mesh_idler_pad_dte_rms", "mesh_idler_pad_dte_std")
WRT = ("idler.segment1.d_outer", "bearing_idler_front.z")


@pytest.fixture(scope="module", autouse=True)
def _promotion():
    # as tests/test_train_gradients.py (solve.py's q_s broadcast; optax's integer counters)
    with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
        yield


@pytest.fixture(scope="module")
def model():
    t = jg.cases.TRAINS["accessory_train"]()
    t = dataclasses.replace(t, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(m.pair, stiffness_model="iso6336"))
        for m in t.meshes))
    return jg.build(t)


# ------------------------------------------------------------------------------ fast


def test_train_geometry_names(model):
    names = sens.parameter_names(model, jg.LevelFlight(0.0))
    for n in ("input.segment2.d_outer", "idler.segment1.d_inner", "pad.segment2.length",
              "bearing3.z", "bearing6.z", "idler.gear_g_idler.z", "pad.gear_g_pad.z",
              "input.gear_g_input.z", "idler.feature3.z"):
        assert n in names, n
    assert len(names) == len(set(names))
    assert not any(n.startswith(("driving.", "driven.")) for n in names)
    p = sens.get_parameters(model, jg.LevelFlight(0.0), (
        "idler.segment1.d_outer", "bearing_idler_rear.z", "idler.gear.z",
        lambda g: g.pad.gears["g_pad"].z, lambda g: g.shafts["input"].segments[1].d_inner,
        lambda g: g.bearings[4].z))
    t = model.case
    idler, pad = t.shafts[1], t.shafts[2]
    node = {n.name: n.z for n in idler.nodes}
    assert float(p["idler.segment1.d_outer"]) == idler.segments[0].d_outer
    assert float(p["bearing_idler_rear.z"]) == pytest.approx(node[t.bearings[3].shaft_node])
    assert float(p["idler.gear.z"]) == pytest.approx(node[idler.gears[0].node])
    assert float(p["pad.gear_g_pad.z"]) == pytest.approx(
        next(n.z for n in pad.nodes if n.name == pad.gears[0].node))
    assert float(p["input.segment2.d_inner"]) == t.shafts[0].segments[1].d_inner
    assert "bearing5.z" in p
    # the gear by its shaft's only gear and by name, the bearing by number and by name: one key
    assert geo.geometry_keys(model, "idler.gear.z") == geo.geometry_keys(model, "idler.gear_g_idler.z")
    assert geo.geometry_keys(model, "bearing3.z") == geo.geometry_keys(model, "bearing_idler_front.z")
    assert geo.geometry_keys(model, "bearing3.z")[0] == 1  # the idler shaft


@pytest.mark.parametrize(
    ("wrt", "match"),
    [
        ("idler.segment3.d_outer", r"segment number 3 must be in 1..2 \(the idler shaft"),
        ("driving.segment1.length", r"no shaft 'driving'; the shafts are \['input', 'idler', 'pad'\]"),
        ("bearing7.z", "bearing number 7 must be in 1..6"),
        ("bearing_nowhere.z", "no bearing named 'nowhere'"),
        ("idler.gear_g_pad.z", "gear 'g_pad' is on shaft 'pad', not 'idler'"),
        ("idler.wheel.z", "the idler shaft has no node or disk 'wheel'"),
        (lambda g: g.middle.segments[0].d_outer, "does not pick a geometry parameter"),
        (("bearing3.z", "bearing_idler_front.z"), "one axial position twice"),
    ],
)
def test_train_geometry_refusals(model, wrt, match):
    wrt = wrt if isinstance(wrt, tuple) else (wrt,)
    with pytest.raises(ValueError, match=match):
        sens.get_parameters(model, jg.LevelFlight(0.0), wrt)


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"idler.segment1.d_inner": 0.06},
         r"idler.segment1.d_inner = 0.06 m is not smaller than idler.segment1.d_outer = 0.05 m"),
        ({"bearing_pad_rear.z": 0.3}, r"is not beyond pad.bearing4.z = 0.3 m"),
        ({"input.segment1.length": -0.01}, r"input.segment1.length = -0.01 m must be positive"),
    ],
)
def test_train_impossible_geometry(model, values, match):
    with pytest.raises(ValueError, match=match):
        sens.set_parameters(model, jg.LevelFlight(0.0), values)


def test_train_design_refusals(model):
    d = jg.BoundedDesign(["idler.segment1.d_outer"], [0.055], [0.07])
    with pytest.raises(ValueError, match=r"'idler.segment1.d_outer' = 0.05 lies outside its bounds"):
        jg.ShaftDesignObjective(model, d, (0.0,), **SETTINGS)
    d = jg.BoundedDesign(["idler.segment1.d_outer"], [0.04], [0.06])
    refused = (
        (jg.ShaftStress("middle", 3e8, 1e9),
         (r"ShaftStress: shaft='middle' is not a shaft of the model; the shafts are "
          r"\['input', 'idler', 'pad'\]")),
        (jg.FrequencyMargin("driven"), "FrequencyMargin: shaft='driven' is not a shaft"),
        (jg.MetricLimit("mesh_nowhere_dte_rms"),
         "unknown metric 'mesh_nowhere_dte_rms' for this model"),
    )
    for c, match in refused:
        with pytest.raises(ValueError, match=match):
            jg.ShaftDesignObjective(model, d, (0.0,), constraints=[c], **SETTINGS)
    with pytest.raises(ValueError, match=r"mass_shafts: shaft='output' is not a shaft"):
        jg.ShaftDesignObjective(model, d, (0.0,), mass_shafts=("idler", "output"), **SETTINGS)


# ------------------------------------------------------------------------------ slow


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.slow
def test_train_jax_rebuild_equals_build(model):
    """Every shaft rebuilt in JAX (traced values at the nominal geometry) against the built
    train, and a perturbed geometry against `jaxgear.build` of the modified Train."""
    geo.basis_selection(model)
    rebuild = eqx.filter_jit(lambda m, v: geo.with_geometry(m, v))

    def compare(out, ref):
        assert _rel(out.mass_matrix(), ref.mass_matrix()) < 1e-10
        assert _rel(out.stiffness_matrix(), ref.stiffness_matrix()) < 1e-10
        assert _rel(out.basis_omega, ref.basis_omega) < 1e-10
        for a, b in zip(out.meshes, ref.meshes, strict=True):
            assert _rel(a.mesh.c_m, b.mesh.c_m) < 1e-10
        assert _rel(out.load_damping, ref.load_damping) < 1e-10
        M = np.asarray(ref.mass_matrix())
        P, P0 = np.asarray(out.basis), np.asarray(ref.basis)
        np.testing.assert_allclose(P.T @ M @ P, np.eye(P.shape[1]), atol=1e-9)
        assert np.max(np.abs(P0 - P @ (P.T @ M @ P0))) < 1e-9  # the same subspace

    # one parameter or more on each shaft; the same keys twice (one compiled rebuild)
    names = ("input.segment2.d_outer", "idler.segment1.d_outer", "bearing_idler_front.z",
             "pad.segment2.d_inner")
    keys = [geo.geometry_keys(model, n) for n in names]
    assert sorted({k[0] for k in keys}) == [0, 1, 2]
    nominal = {k: geo.nominal_value(model, k) for k in keys}
    compare(rebuild(model, {k: jnp.asarray(v) for k, v in nominal.items()}), model)
    # a perturbed geometry: the fresh build has the same mesh topology, so round-off
    vals = dict(zip(keys, (1.05 * nominal[keys[0]], 0.052, 0.020, 0.020)))
    out = rebuild(model, {k: jnp.asarray(v) for k, v in vals.items()})
    fresh = jg.build(geo.rebuild_case(model, vals))
    compare(out, fresh)
    assert _rel(out.mass_matrix(), model.mass_matrix()) > 1e-3  # the change is real
    # the rebuilt Train holds the geometry
    t = geo.rebuild_case(model, vals)
    assert t.shafts[1].segments[0].d_outer == 0.052 and t.shafts[2].segments[1].d_inner == 0.020
    assert next(n.z for n in t.shafts[1].nodes if n.name == "bearing3") == 0.020


@pytest.fixture(scope="module")
def gradients(model):
    from jaxgear.sensitivity import _probe  # the forward program sensitivities compiled

    man = jg.LevelFlight(10 * jg.G0)
    metrics = MEANS + FLUCT
    s = jg.sensitivities(model, man, metrics=metrics, wrt=WRT, mode="forward", **SETTINGS)
    fd = []
    for name in WRT:
        key = geo.geometry_keys(model, name)
        p0 = geo.nominal_value(model, key)
        h = 5e-5 if key[1] == "z" else 1e-3 * p0
        vals = []
        for sign in (1, -1):
            # a fresh build of the modified Train (rigid ground: no casing to swap), with the
            # nominal model's static fields so that the compiled forward program is reused
            fresh = jg.build(geo.rebuild_case(model, {key: p0 + sign * h}))
            fresh = dataclasses.replace(fresh, case=model.case)
            vals.append(np.asarray(_probe(fresh, man, metrics, SETTINGS)[0]))
        fd.append((vals[0] - vals[1]) / (2 * h))
    return metrics, np.asarray(s.jacobian), np.stack(fd, axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("j", range(len(WRT)), ids=WRT)
def test_train_geometry_gradient_matches_full_rebuild(gradients, j):
    """Forward mode (2 tangents) against central differences of fresh builds (h = 1e-3 of
    the diameter, 50 µm of the position): 1e-3 relative for the means, 1e-2 fluctuations."""
    metrics, J, FD = gradients
    for i, m in enumerate(metrics):
        tol = 1e-3 if m in MEANS else 1e-2
        assert abs(FD[i, j]) > 0, (WRT[j], m)
        err = abs(J[i, j] - FD[i, j]) / abs(FD[i, j])
        assert err <= tol, (WRT[j], m, J[i, j], FD[i, j], err)


def _plane_frequencies(sub, bearing_nodes):
    """Bending frequencies of a condensed shaft on rigid radial supports at `bearing_nodes`
    (x–z plane: ux of the free nodes, θy of all), NumPy, Hz."""
    keep = []
    for i, n in enumerate(sub.node_names):
        if n not in bearing_nodes:
            keep.append(6 * i)
        keep.append(6 * i + 4)
    keep = np.asarray(keep)
    K = np.asarray(sub.stiffness)[np.ix_(keep, keep)]
    M = np.asarray(sub.M)[np.ix_(keep, keep)]
    lam = scipy.linalg.eigh(0.5 * (K + K.T), 0.5 * (M + M.T), eigvals_only=True)
    return np.sqrt(lam) / (2 * np.pi)


@pytest.mark.slow
def test_train_shaft_design_objective(model):
    """The shaft-design objective on the train: the mass of a set of shafts (the idler alone)
    against the hand formula, the frequency margin of a named shaft against a NumPy
    eigensolve of a fresh build, a per-mesh metric limit, per-shaft section loads."""
    names = ("idler.segment1.d_outer", "bearing_idler_front.z")
    design = jg.BoundedDesign(names, [0.045, 0.008], [0.060, 0.030])
    cons = [jg.ShaftStress("idler", 650e6, 1200e6), jg.FrequencyMargin("idler", 0.2),
            jg.MetricLimit("mesh_idler_pad_dte_rms")]
    obj = jg.ShaftDesignObjective(model, design, (0.0, 20.0), constraints=cons,
                                  mass_shafts=("idler",), **SETTINGS)
    new = {"idler.segment1.d_outer": 0.052, "bearing_idler_front.z": 0.020}

    @eqx.filter_jit
    def terms(o, z):  # ShaftDesignObjective.terms, and the point it comes from
        pt, ok = o.point(z)
        return {"objective": o.objective_value(pt), "ok": ok,
                **{c.label: c(pt) for c in o.constraints}}, pt

    z0 = design.from_params(dict(zip(names, obj.baseline)))
    z1 = design.from_params(new)
    (t0, _), (t1, p1) = terms(obj, z0), terms(obj, z1)
    assert bool(t0["ok"]) and bool(t1["ok"])
    assert float(t0["objective"]) == pytest.approx(1.0, rel=1e-12)
    assert float(t0["worst-case mesh_idler_pad_dte_rms"]) == pytest.approx(0.0, abs=1e-12)
    # mass of the idler alone: rho pi/4 sum (do^2 - di^2) L
    idler = model.case.shafts[1]

    def mass(d1):
        return idler.material.rho * sum(
            0.25 * math.pi * ((d1 if j == 0 else s.d_outer) ** 2 - s.d_inner**2) * s.length
            for j, s in enumerate(idler.segments))

    assert float(t1["objective"]) == pytest.approx(mass(0.052) / mass(0.05), rel=1e-12)
    assert float(p1.shaft_mass("idler")) == pytest.approx(mass(0.052), rel=1e-12)
    assert float(p1.shaft_mass()) == pytest.approx(float(jnp.sum(p1.masses)), rel=1e-14)
    # every per-shaft field has the train's three shafts; each shaft sees 575 Hz (23 x 25 Hz)
    assert p1.shaft_names == ("input", "idler", "pad") and p1.masses.shape == (3,)
    assert len(p1.bending) == len(p1.sections) == len(p1.f_modes) == 3
    assert p1.shaft_f_mesh == pytest.approx((575.0,) * 3, rel=1e-12)
    # the frequency margin of the idler at the new geometry: a fresh NumPy build's shaft
    fresh = jg.build(geo.rebuild_case(model, {geo.geometry_keys(model, n): v
                                              for n, v in new.items()}))
    brg = {b.shaft_node for b in model.case.bearings if b.shaft == "idler"}
    f = _plane_frequencies(fresh.substructures[1], brg)
    np.testing.assert_allclose(np.asarray(p1.f_modes[1]), f, rtol=1e-8)
    g_exact = 1.2 * 575.0 / f[0] - 1.0
    g = float(t1["idler shaft frequency margin"])
    assert g_exact - 1e-10 <= g <= g_exact + cons[1].temperature * np.log(len(f)) + 1e-10
    # the stress of the idler changes with its diameter and bearing position
    u0, u1 = (float(t["idler shaft stress"]) for t in (t0, t1))
    assert np.isfinite(u0) and np.isfinite(u1) and abs(u1 - u0) > 1e-4 * abs(1.0 + u0)
