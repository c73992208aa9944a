"""Base motion (docs/maneuvers.md): level flight, centrifuge arm, general maneuvers."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.maneuver import GeneralManeuver, LevelFlight, RotatingBase

G0 = 9.80665


def test_level_flight_a_eff_and_no_rotation():
    m = LevelFlight(5 * G0)
    np.testing.assert_array_equal(np.asarray(m.a_eff(0.3)), [5 * G0, G0, 0.0])
    np.testing.assert_array_equal(np.asarray(LevelFlight(-2.0, gravity=0.0).a_eff(0.0)),
                                  [-2.0, 0.0, 0.0])
    assert np.all(np.asarray(m.omega(1.0)) == 0) and np.all(np.asarray(m.omega_dot(1.0)) == 0)
    assert jg.G0 == G0


def test_level_flight_profile_and_vmap():
    m = LevelFlight(3.0, profile=jnp.sin)
    np.testing.assert_allclose(float(m.a_eff(0.7)[0]), 3.0 * np.sin(0.7), rtol=1e-15)
    batch = eqx.filter_vmap(lambda a: LevelFlight(a * G0))(jnp.array([-5.0, 0.0, 5.0]))
    a = jax.vmap(lambda mm: mm.a_eff(0.0))(batch)
    np.testing.assert_allclose(np.asarray(a[:, 0]), [-5 * G0, 0.0, 5 * G0], rtol=1e-15)


@pytest.mark.parametrize(("rpm", "g"), [(33.8, 10.0), (47.9, 20.0), (58.6, 30.0)])
def test_rotating_base_centrifuge_arm_levels(rpm, g):
    # docs/maneuvers.md#rotating-base-centrifuge, docs/reference-cases.md#b-centrifuge-test-rig: R = 7.8 m at 33.8 / 47.9 / 58.6 r/min gives 10 / 20 / 30 g (0.5 %)
    m = RotatingBase(7.8, rpm)
    omega = rpm * 2 * np.pi / 60
    np.testing.assert_allclose(float(m.centrifugal_acceleration), omega**2 * 7.8, rtol=1e-14)
    assert abs(float(m.centrifugal_acceleration) / (g * G0) - 1.0) < 5e-3
    # at the origin: inertial acceleration −Ω²R x̂ (towards the arm axis), i.e. a load +Ω²R x̂
    a = np.asarray(m.a_eff(0.0))
    np.testing.assert_allclose(a, [-(omega**2) * 7.8, G0, 0.0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(m.omega(0.0)), [0.0, omega, 0.0], rtol=1e-14)
    assert np.all(np.asarray(m.omega_dot(0.0)) == 0)
    # the same arm given in SI
    m2 = RotatingBase(7.8, speed=omega)
    assert float(m2.centrifugal_acceleration) == pytest.approx(float(m.centrifugal_acceleration),
                                                               rel=1e-14)


def test_rotating_base_validation():
    with pytest.raises(ValueError, match="exactly one of speed_rpm"):
        RotatingBase(7.8)
    with pytest.raises(ValueError, match="exactly one of speed_rpm"):
        RotatingBase(7.8, 30.0, speed=3.0)
    with pytest.raises(ValueError, match=r"radius=-1.0 m must be >= 0"):
        RotatingBase(-1.0, 30.0)
    with pytest.raises(ValueError, match=r"speed=nan must be finite"):
        RotatingBase(7.8, speed=float("nan"))
    # construction under vmap (traced fields) is not blocked by the checks
    batch = eqx.filter_vmap(lambda s: RotatingBase(7.8, speed=s))(jnp.array([1.0, 2.0]))
    a = jax.vmap(lambda mm: mm.centrifugal_acceleration)(batch)
    np.testing.assert_allclose(np.asarray(a), [7.8, 31.2], rtol=1e-14)


def test_general_maneuver_omega_dot_by_jvp():
    def omega_fn(t):
        return jnp.stack([jnp.sin(3 * t), t**2, jnp.cos(t)])

    m = GeneralManeuver(acceleration=lambda t: jnp.stack([2.0 * t, 0.0 * t, 1.0 + 0.0 * t]),
                        omega_fn=omega_fn)
    t = 0.4
    np.testing.assert_allclose(np.asarray(m.omega_dot(t)),
                               [3 * np.cos(3 * t), 2 * t, -np.sin(t)], rtol=1e-13)
    np.testing.assert_allclose(np.asarray(m.omega(t)), np.asarray(omega_fn(t)), rtol=1e-15)
    # default gravity (0, −G0, 0): a_eff = r̈_o − g
    np.testing.assert_allclose(np.asarray(m.a_eff(t)), [0.8, G0, 1.0], rtol=1e-15)
    # an explicit omega_dot_fn wins
    m2 = GeneralManeuver(acceleration=lambda t: jnp.zeros(3), omega_fn=omega_fn,
                         omega_dot_fn=lambda t: jnp.ones(3))
    np.testing.assert_array_equal(np.asarray(m2.omega_dot(t)), [1.0, 1.0, 1.0])
    # no rotation given: zero
    m3 = GeneralManeuver(acceleration=lambda t: jnp.zeros(3))
    assert np.all(np.asarray(m3.omega(t)) == 0) and np.all(np.asarray(m3.omega_dot(t)) == 0)


def test_general_maneuver_reduces_to_level_flight():
    a = 7.0 * G0
    g = GeneralManeuver(acceleration=lambda t: jnp.stack([a + 0.0 * t, 0.0 * t, 0.0 * t]))
    np.testing.assert_array_equal(np.asarray(g.a_eff(0.2)), np.asarray(LevelFlight(a).a_eff(0.2)))
