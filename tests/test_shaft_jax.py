"""JAX shaft build and geometry parameters (jaxgear/fe/shaft_jax.py, jaxgear/geometry.py).

Fast tier: the JAX build against the NumPy build (nominal and a perturbed geometry, shafts
alone), the rebuilt Ritz basis at the nominal geometry, beam statics of the bearing reactions
after a bearing is moved, parameter names and selectors, impossible geometries. The FD checks
of the whole pipeline are in tests/test_shaft_jax_gradients.py (slow tier).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear import geometry as geo
from jaxgear import sensitivity as sens
from jaxgear.fe import shaft_jax as sj
from jaxgear.fe.shaft import condense_shaft, shaft_fe
from jaxgear.gearbox import nonlinear_elements, nonlinear_force

FIELDS = ("K", "M_base", "G_base", "L_base", "Mt", "Md", "Mp", "Gp", "Lt", "node_positions")


def _numpy_shaft(shaft, name, origin):
    fe = shaft_fe([(s.length, s.d_outer, s.d_inner) for s in shaft.segments], shaft.material.E,
                  shaft.material.nu, shaft.material.rho,
                  required_z=[n.z for n in shaft.nodes] + [d.z for d in shaft.disks],
                  max_element_length=shaft.element_length)
    return condense_shaft(fe, [(n.name, n.kind, n.z) for n in shaft.nodes],
                          [(d.name, d.z, d.mass, d.Id, d.Ip) for d in shaft.disks],
                          name=name, origin=origin)


def _assert_same(sub, ref, rtol=1e-10):
    for f in FIELDS:
        a, b = np.asarray(getattr(sub, f)), np.asarray(getattr(ref, f))
        assert a.shape == b.shape, f
        scale = max(np.max(np.abs(b)), 1e-300)
        assert np.max(np.abs(a - b)) <= rtol * scale, (f, np.max(np.abs(a - b)) / scale)


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]


@pytest.fixture(scope="module")
def layouts(model):
    return geo.model_layouts(model)


_build_jit = eqx.filter_jit(sj.shaft_substructure)


@pytest.mark.parametrize("s", [0, pytest.param(1, marks=pytest.mark.slow)])
def test_jax_build_equals_numpy_at_nominal(model, layouts, s):
    """Mass, stiffness, gyroscopic matrices, body loads and disk matrices to 1e-10."""
    sub = _build_jit(layouts[s], layouts[s].nominal_geometry())
    _assert_same(sub, model.substructures[s])
    # the model stores K at the material's modulus (E / E_ref = 1)
    np.testing.assert_allclose(np.asarray(sub.stiffness), np.asarray(model.substructures[s].stiffness),
                               rtol=0, atol=1e-10 * float(np.max(np.abs(sub.K))))


def test_jax_build_equals_numpy_perturbed(model, layouts):
    """A perturbed geometry (diameters, bore, a length, a bearing and the gear moved) against
    shaft_fe + condense_shaft of the same geometry: the same mesh topology, so round-off."""
    lay = layouts[0]
    vals = {(0, "d_outer", 1): 0.043, (0, "d_inner", 1): 0.018, (0, "length", 0): 0.047,
            (0, "z", lay.group_of("bearing1")): 0.071, (0, "z", lay.group_of("gear")): 0.137}
    case = geo.rebuild_case(model, vals)
    ref = _numpy_shaft(case.driving_shaft, "driving", lay.origin)
    sub = _build_jit(lay, geo.shaft_geometries(model, vals)[0])
    _assert_same(sub, ref)
    # the gear disk moved with the gear node, the other nodes kept their z
    z = {n.name: n.z for n in case.driving_shaft.nodes}
    assert z["gear"] == 0.137 and case.driving_shaft.disks[0].z == 0.137
    assert z["bearing1"] == 0.071 and z["bearing2"] == model.case.driving_shaft.nodes[5].z


@pytest.mark.slow
def test_rebuilt_basis_at_nominal(model):
    """The JAX Ritz basis of the unchanged model: the build's frequencies and subspace."""
    geo.basis_selection(model)  # concrete, once (the traced rebuild below reuses it)
    out = eqx.filter_jit(lambda m: geo.with_geometry(m, {(1, "d_outer", 0): jnp.asarray(0.05)}))(model)
    w0 = np.asarray(model.basis_omega)
    np.testing.assert_allclose(np.asarray(out.basis_omega), w0, rtol=1e-10)
    M = np.asarray(model.mass_matrix())
    P, P0 = np.asarray(out.basis), np.asarray(model.basis)
    # P is M-orthonormal and spans the build's basis
    np.testing.assert_allclose(P.T @ M @ P, np.eye(P.shape[1]), atol=1e-9)
    assert np.max(np.abs(P0 - P @ (P.T @ M @ P0))) < 1e-9
    np.testing.assert_allclose(float(out.mesh.mesh.c_m), float(model.mesh.mesh.c_m), rtol=1e-12)


def _reactions(model, man):
    """Static bearing loads of bearings 1, 2 (x, y) and the mesh load on the pinion node."""
    q = jg.static_equilibrium(model, man)
    R = np.stack([np.asarray(model.bearings[i].load(q, jnp.zeros_like(q)))[:2] for i in (0, 1)])
    els = nonlinear_elements(model)
    F = nonlinear_force(els, 0.0, q, jnp.zeros_like(q), static=True)
    return R, np.asarray(F)[np.asarray(model.mesh_dofs[:6])]


def _statics(z1, z2, zg, Fg):
    """Reactions on the shaft at z1, z2 of a shaft loaded by Fg (6-vector) at zg: ΣF = 0,
    ΣM about the axis origin = 0 (supports without moment stiffness)."""
    A = np.array([[1.0, 1.0], [z1, z2]])
    Rx = np.linalg.solve(A, [-Fg[0], -(zg * Fg[0] + Fg[4])])
    Ry = np.linalg.solve(A, [-Fg[1], -(zg * Fg[1] - Fg[3])])
    return np.stack([Rx, Ry], axis=1)


@pytest.mark.slow
def test_moving_a_bearing_follows_beam_statics(model):
    """Bearings 1, 2 without tilt stiffness hold the pinion shaft statically determinately:
    their reactions are fixed by the mesh load and the axial positions. Moving bearing 1 by
    8 mm changes them exactly as the statics of the new span says (and not as the old)."""
    k = [b.k.at[3:5].set(0.0) for b in model.bearings[:2]]
    m0 = eqx.tree_at(lambda m: (m.bearings[0].k, m.bearings[1].k), model, tuple(k))
    man = jg.LevelFlight(0.0, gravity=0.0)
    zs = model.case.driving_shaft.z_start
    z = {n.name: n.z + zs for n in model.case.driving_shaft.nodes}
    key = geo.geometry_keys(m0, "bearing1.z")
    for dz in (0.0, 0.008):
        m = geo.with_geometry(m0, {key: z["bearing1"] - zs + dz}) if dz else m0
        R, Fg = _reactions(m, man)
        # the load on the bearing is minus the reaction on the shaft
        want = -_statics(z["bearing1"] + dz, z["bearing2"], z["gear"], Fg)
        np.testing.assert_allclose(R, want, rtol=1e-8, atol=1e-8 * np.max(np.abs(R)))
        if dz:
            old = -_statics(z["bearing1"], z["bearing2"], z["gear"], Fg)
            assert np.max(np.abs(R - old)) > 1e-2 * np.max(np.abs(R))
    # the moved model's case holds the new geometry (a concrete rebuild)
    assert m.case.driving_shaft.nodes[1].z == pytest.approx(z["bearing1"] - zs + 0.008)


def test_names_and_selectors(model):
    names = sens.parameter_names(model, jg.LevelFlight(0.0))
    for n in ("driven.segment2.d_outer", "driving.segment1.length", "driving.segment2.d_inner",
              "bearing1.z", "bearing4.z", "driving.gear.z", "driven.gear.z", "driving.input.z"):
        assert n in names
    assert len(names) == len(set(names))
    sel = {
        (lambda g: g.driven.segments[1].d_outer): "driven.segment2.d_outer",
        (lambda g: g.driving.segments[0].length): "driving.segment1.length",
        (lambda g: g.bearings[2].z): "bearing3.z",
        (lambda g: g.driving.gear.z): "driving.gear.z",
        (lambda g: g.driven.nodes["output"].z): "driven.output.z",
    }
    for f, n in sel.items():
        assert geo.selector_name(model, f) == n
    p = sens.get_parameters(model, jg.LevelFlight(0.0),
                            [lambda g: g.driven.segments[0].d_outer, "bearing3.z", "driven.gear.z"])
    assert float(p["driven.segment1.d_outer"]) == 0.05
    assert float(p["bearing3.z"]) == pytest.approx(0.016)
    assert float(p["driven.gear.z"]) == pytest.approx(0.090)


@pytest.mark.parametrize(
    ("wrt", "match"),
    [
        ("driven.segment3.d_outer", "segment number 3 must be in 1..2"),
        ("driving.segment0.length", "unknown sensitivity parameter"),
        ("bearing7.z", "bearing number 7"),
        ("driving.wheel.z", "no node or disk 'wheel'"),
        (lambda g: g.driven.segments[5].d_outer, "does not pick a geometry parameter"),
        (lambda g: g.driven.segments[0], "not one parameter"),
    ],
)
def test_bad_geometry_names(model, wrt, match):
    with pytest.raises(ValueError, match=match):
        sens.get_parameters(model, jg.LevelFlight(0.0), (wrt,))


def test_same_position_twice(model):
    with pytest.raises(ValueError, match="one axial position twice"):
        sens.get_parameters(model, jg.LevelFlight(0.0), ("driving.gear.z", "driving.pinion.z"))


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"driven.segment1.d_inner": 0.06},
         r"driven.segment1.d_inner = 0.06 m is not smaller than driven.segment1.d_outer = 0.05 m"),
        ({"bearing2.z": 0.25}, r"the shaft end is not beyond driving.bearing2.z = 0.25 m"),
        ({"driving.segment2.length": 0.15}, r"the shaft end is not beyond driving.bearing2.z = 0.214"),
        ({"bearing3.z": 0.06}, r"driven.feature3.z = 0.053 m is not beyond driven.bearing3.z"),
        ({"driven.segment2.d_outer": -0.01}, r"driven.segment2.d_outer = -0.01 m must be positive"),
        # 0.2 m from the driving shaft's start (-0.06 m) is 0.14 m: between the casing's end
        # walls (0-0.012 m and 0.148-0.16 m), so the bore would leave its wall
        ({"bearing2.z": 0.2}, (r"bearing 'bearing2': its bore at z = 0.14 m .* leaves the casing's "
                               r"end walls \(\[0, 0.012\] or \[0.148, 0.16\] m\)")),
    ],
)
def test_impossible_geometry(model, values, match):
    with pytest.raises(ValueError, match=match):
        sens.set_parameters(model, jg.LevelFlight(0.0), values)


def test_geometry_valid_traced(model, layouts):
    lay = layouts[1]
    f = jax.jit(lambda d: sj.geometry_valid(lay, dataclasses.replace(
        lay.nominal_geometry(), d_inner=jnp.asarray([d, 0.025]))))
    assert bool(f(0.03)) and not bool(f(0.05))


def test_bearing_outside_its_end_wall_is_invalid(model):
    """`geometry.valid` (traceable) refuses a bearing moved out of the casing wall that carries
    it, as `problems` does, and accepts a move within the wall."""
    key = geo.geometry_keys(model, "bearing2.z")
    f = jax.jit(lambda z: geo.valid(model, {key: z}))
    assert bool(f(0.212)) and not bool(f(0.2))
    assert geo.problems(model, {key: 0.212}) == []
    assert len(geo.problems(model, {key: 0.2})) == 1
