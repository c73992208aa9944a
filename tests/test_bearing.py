"""Bearing element (docs/bearings.md): load formula, sign convention, components, validation."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.bearing import LinearBearing, bearing_load_components


def _bearing(k=None, c=None):
    k = jnp.array([5e8, 4e8, 2e8, 5e4, 6e4, 0.0]) if k is None else k
    c = jnp.array([2e3, 1.5e3, 1e3, 1.0, 2.0, 0.0]) if c is None else c
    return LinearBearing(name="b", k=k, c=c, shaft_dofs=(0, 1, 2, 3, 4, 5),
                         casing_dofs=(8, 9, 10, 11, 12, 13))


def test_load_formula_against_hand_matrix_product():
    b = _bearing()
    rng = np.random.default_rng(0)
    q, qd = rng.normal(size=14) * 1e-5, rng.normal(size=14) * 1e-3
    K, C = np.diag(np.asarray(b.k)), np.diag(np.asarray(b.c))
    expected = K @ (q[0:6] - q[8:14]) + C @ (qd[0:6] - qd[8:14])
    got = np.asarray(b.load(jnp.asarray(q), jnp.asarray(qd)))
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(np.asarray(b.K), K, rtol=0, atol=0)
    np.testing.assert_allclose(np.asarray(b.C), C, rtol=0, atol=0)


def test_sign_journal_pushed_plus_x_loads_bearing_plus_x():
    # shaft journal displaced +x relative to the bore: the shaft pushes the bearing towards +x
    b = _bearing()
    q = jnp.zeros(14).at[0].set(1e-6).at[9].set(-1e-6)  # journal +1 µm x, bore -1 µm y
    F = np.asarray(b.load(q, jnp.zeros(14)))
    np.testing.assert_allclose(F, [5e8 * 1e-6, 4e8 * 1e-6, 0, 0, 0, 0], rtol=1e-14, atol=1e-12)
    # rigid common motion of journal and bore transmits nothing
    q2 = jnp.zeros(14).at[0:6].set(jnp.arange(6.0)).at[8:14].set(jnp.arange(6.0))
    assert np.all(np.asarray(b.load(q2, q2)) == 0.0)


def test_theta_z_free_by_default_case_data():
    # the bearing built from case data carries no torsion (docs/bearings.md: θz free)
    import jaxgear as jg

    for case in (jg.cases.agb_linear(), jg.cases.centrifuge_rig_linear()):
        for br in case.bearings:
            assert br.k_torsion == 0.0


@pytest.mark.parametrize(
    ("fx", "fy", "angle"),
    [(3.0, 4.0, np.arctan2(4.0, 3.0)), (-1.0, 0.0, np.pi), (0.0, -2.0, -np.pi / 2),
     (-3.0, -3.0, -3 * np.pi / 4)],
)
def test_components_radial_and_angle(fx, fy, angle):
    F = jnp.array([fx, fy, 7.0, 1.0, 2.0, 0.0])
    c = bearing_load_components(F)
    assert float(c["x"]) == fx and float(c["y"]) == fy and float(c["z"]) == 7.0
    np.testing.assert_allclose(float(c["radial"]), np.hypot(fx, fy), rtol=1e-14)
    np.testing.assert_allclose(float(c["angle"]), angle, rtol=1e-14)


def test_components_batched_time_axis():
    F = jnp.stack([jnp.array([3.0, 4.0, 0, 0, 0, 0]), jnp.array([0.0, 5.0, 0, 0, 0, 0])])
    c = bearing_load_components(F)
    np.testing.assert_allclose(np.asarray(c["radial"]), [5.0, 5.0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(c["angle"]), [np.arctan2(4, 3), np.pi / 2], rtol=1e-14)


def test_validation_errors_name_field_and_value():
    with pytest.raises(ValueError, match=r"k has shape \(5,\), expected \(6,\)"):
        _bearing(k=jnp.ones(5))
    with pytest.raises(ValueError, match=r"'b': k = \[-1.0, .*must be finite and >= 0"):
        _bearing(k=jnp.array([-1.0, 1, 1, 1, 1, 0]))
    with pytest.raises(ValueError, match=r"c = \[nan, .*must be finite"):
        _bearing(c=jnp.array([jnp.nan, 1, 1, 1, 1, 0]))


def test_shape_checked_under_tracing_too():
    import jax

    with pytest.raises(ValueError, match=r"k has shape \(5,\), expected \(6,\)"):
        jax.jit(lambda k: _bearing(k=k).k)(jnp.ones(5))
    # values are only checked when concrete: a traced bearing with valid shapes builds
    assert jax.jit(lambda k: _bearing(k=k).k.sum())(jnp.ones(6)) == 6.0


def test_rigid_ground_bearing_uses_the_journal_only():
    b = LinearBearing(name="g", k=jnp.array([5e8, 5e8, 0.0, 1e4, 1e4, 0.0]), c=jnp.zeros(6),
                      shaft_dofs=(6, 7, 8, 9, 10, 11), casing_dofs=None)
    q = jnp.arange(12.0) * 1e-6
    np.testing.assert_allclose(np.asarray(b.load(q, jnp.zeros(12))),
                               np.asarray(b.k) * np.arange(6, 12.0) * 1e-6, rtol=1e-15)
    assert b.dofs == (6, 7, 8, 9, 10, 11) and b.load(q, q)[2] == 0.0  # floating: no axial load
    K, _C = b.linearise(jnp.zeros(6))
    np.testing.assert_array_equal(np.asarray(K), np.diag(np.asarray(b.k)))
