"""A one-mesh gear train (`Train.from_case` + `build_train`) equals the two-shaft model of
`jaxgear.build`: the same matrices, Ritz basis and loads (fast, ISO 6336 stiffness), and the
same static equilibrium and response of the accessory gearbox on rigid ground (slow)."""

import dataclasses

import numpy as np
import pytest

import jaxgear as jg
from jaxgear import build_train
from jaxgear.train import Train


def _rigid(case, **gp):
    return dataclasses.replace(case, casing=jg.RigidCasing(),
                               gear_pair=dataclasses.replace(case.gear_pair, **gp))


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def _model_mismatches(m0, m1) -> list[str]:
    """What differs between the two-shaft model `m0` and the one-mesh train model `m1` (empty:
    the same model to the stated tolerances)."""
    bad = []
    if not (m1.n_dof == m0.n_dof and m1.n_modes == m0.n_modes and m1.n_shafts == 2):
        bad.append(f"sizes: {(m1.n_dof, m1.n_modes, m1.n_shafts)} vs {(m0.n_dof, m0.n_modes, 2)}")
    for f in ("mass_matrix", "stiffness_matrix", "damping_matrix", "torque_vector",
              "body_load_matrix"):
        if not _rel(getattr(m0, f)(), getattr(m1, f)()) <= 1e-9:
            bad.append(f)
    if not _rel(m0.spin, m1.spin) <= 1e-12:
        bad.append("spin")
    if not _rel(m0.basis_omega, m1.basis_omega) <= 1e-9:
        bad.append("basis_omega")
    # modes up to sign (the same eigen-solve of the same matrices)
    if not _rel(np.abs(np.asarray(m0.basis)), np.abs(np.asarray(m1.basis))) <= 1e-9:
        bad.append("basis")
    if (m1.mesh_dofs, m1.input_dof, m1.output_dof) != (m0.mesh_dofs, m0.input_dof, m0.output_dof):
        bad.append("dofs")
    if float(m1.load_damping) != pytest.approx(float(m0.load_damping), rel=1e-12):
        bad.append("load_damping")
    if m1.f_mesh != m0.f_mesh:
        bad.append("f_mesh")
    return bad


# the AGB variant is slow (measured 16 s in a fresh process: the first build compiles)
@pytest.mark.parametrize("name", [pytest.param("agb_linear", marks=pytest.mark.slow),
                                  "centrifuge_rig_linear"])
def test_one_mesh_train_is_the_two_shaft_model(name):
    case = _rigid(getattr(jg.cases, name)(), stiffness_model="iso6336")
    assert _model_mismatches(jg.build(case), build_train(Train.from_case(case))) == []


@pytest.mark.slow
def test_one_mesh_train_statics_and_response_equal_the_two_shaft_model():
    """The AGB (sliced stiffness, TE, runout) on rigid ground at +10 g. Measured 68 s."""
    case = _rigid(jg.cases.agb_linear())
    m0, m1 = jg.build(case), build_train(Train.from_case(case))
    assert _model_mismatches(m0, m1) == []
    man = jg.LevelFlight(accel=10 * jg.G0)
    assert _rel(jg.static_equilibrium(m0, man), jg.static_equilibrium(m1, man)) <= 1e-9
    kw = {"duration": 2 / m0.f_mesh, "transient": 1e-3}
    r0, r1 = jg.simulate(m0, man, **kw), jg.simulate(m1, man, **kw)
    for a, b in zip(jax_leaves(r0), jax_leaves(r1)):
        assert _rel(a, b) <= 1e-9


def jax_leaves(r):
    import equinox as eqx
    import jax

    return [x for x in jax.tree_util.tree_leaves(eqx.filter(r, eqx.is_inexact_array))
            if np.size(x) > 0]


@pytest.mark.slow
def test_one_mesh_train_with_the_coarse_box_casing(agb_coarse):
    """The coarse AGB with its box casing (the casing's bores from the train's shafts).
    Measured 35 s (plus 30 s for the session fixture's build)."""
    case, m0 = agb_coarse
    m1 = build_train(Train.from_case(case))
    assert m1.measurement_dofs == m0.measurement_dofs
    assert _model_mismatches(m0, m1) == []
    man = jg.LevelFlight(accel=20 * jg.G0)
    assert _rel(jg.static_equilibrium(m0, man), jg.static_equilibrium(m1, man)) <= 1e-9
