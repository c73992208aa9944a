"""Bearing life (docs/bearings.md#life): ISO 281 against a hand calculation with catalogue
values, the smoothed e switch against the standard's step, the life from the element loads
against ISO 281 at the reference distribution, gradients against finite differences."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import central_difference

import jaxgear as jg
from jaxgear import life

RPM = 2 * np.pi / 60


def _bearing(cls=jg.BallBearing, speed_rpm=3000.0, **kw):
    spec = cls(name="b", shaft="driving", shaft_node="n", casing_node="c",
               residual_stiffness=0.0, **kw)
    return spec.element(shaft_dofs=tuple(range(6)), casing_dofs=None).with_shaft_speed(
        speed_rpm * RPM)


@pytest.fixture(scope="module")
def b6205():
    return _bearing(designation="6205")


def test_L10_against_a_hand_calculation(b6205):
    b = b6205
    # SKF catalogue: 6205 C = 14.8 kN, C0 = 7.8 kN, f0 = 14; ISO 281 Table 3
    # (1) Fr = 2 kN, Fa = 0.2 kN: f0 Fa/C0 = 0.359, e = 0.22 + (0.359-0.345)/(0.689-0.345)·0.04
    #     = 0.2216 > Fa/Fr = 0.1: P = Fr = 2000 N; L10 = (14.8/2)^3 = 405.224 Mrev;
    #     at 3000 r/min: L10h = 405.224e6 / (60 · 3000) = 2251.2 h
    # (2) Fr = 2 kN, Fa = 1 kN: f0 Fa/C0 = 1.7949, between 1.38 (e 0.30, Y 1.45) and 2.07
    #     (e 0.34, Y 1.31): t = 0.60130, e = 0.32405, Y = 1.36582 < Fa/Fr = 0.5:
    #     P = 0.56·2000 + 1.36582·1000 = 2485.82 N; L10 = (14800/2485.82)^3 = 211.05 Mrev
    t = (14 * 1000 / 7800 - 1.38) / (2.07 - 1.38)
    Y = 1.45 + t * (1.31 - 1.45)
    P2 = 0.56 * 2000 + Y * 1000
    for F, P_hand in (((2000.0, 0.0, 200.0), 2000.0), ((0.0, 2000.0, -1000.0), P2)):
        Fb = jnp.array([*F, 0.0, 0.0, 0.0])
        P_step = float(life.equivalent_load(b, Fb, width=1e-6))
        np.testing.assert_allclose(P_step, P_hand, rtol=1e-6)
        # the smoothed switch (5 % of e) is within 0.5 % this far from e
        np.testing.assert_allclose(float(life.equivalent_load(b, Fb)), P_hand, rtol=5e-3)
        L10 = float(life.rating_life(b, P_step))
        np.testing.assert_allclose(L10, (14800 / P_hand) ** 3, rtol=1e-12)
        np.testing.assert_allclose(float(life._hours(b, L10)), L10 * 1e6 / (60 * 3000), rtol=1e-12)
    np.testing.assert_allclose(2251.2, (14.8 / 2) ** 3 * 1e6 / (60 * 3000), rtol=1e-4)
    np.testing.assert_allclose(211.05, (14800 / P2) ** 3, rtol=1e-4)
    # roller NU205: P = Fr, p = 10/3; C = 32.5 kN: (32.5/5)^(10/3) = 512.8 Mrev
    r = _bearing(jg.RollerBearing, designation="NU205")
    P = life.equivalent_load(r, jnp.array([3000.0, 4000.0, 700.0, 0, 0, 0]))
    np.testing.assert_allclose(float(P), 5000.0, rtol=1e-12)
    np.testing.assert_allclose(float(life.rating_life(r, P)), 6.5 ** (10 / 3), rtol=1e-12)


def test_e_switch_converges_to_the_step(b6205):
    Fr = 2000.0
    e = 0.26 + (14 * 0.55 * Fr / 7800 - 0.689) / (1.03 - 0.689) * 0.02  # near Fa/Fr = e
    Fb = jnp.array([Fr, 0.0, 0.55 * Fr, 0, 0, 0])
    P0 = float(life.equivalent_load(b6205, Fb, width=1e-9))
    errs = [abs(float(life.equivalent_load(b6205, Fb, width=w)) - P0) for w in (0.2, 0.05, 0.0125)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.002 * P0
    assert 0.55 > e  # the point is above e: the step gives X Fr + Y Fa


@eqx.filter_jit
def _solve(b, W):
    """Journal displacement (ux, uy, uz; no tilt) at which the bearing carries the load W."""
    def res(u, args):
        b, W = args
        return (b.force(jnp.concatenate([u, jnp.zeros(3)]), jnp.zeros(6), 0.0)[:3] - W) / 1e3

    sol = optx.root_find(res, optx.Newton(rtol=1e-12, atol=1e-12), jnp.array([0.0, -30e-6, 0.0]),
                         args=(b, W), max_steps=100)
    return jnp.concatenate([sol.value, jnp.zeros(3)])


@pytest.mark.slow
def test_distribution_life_is_iso281_at_the_reference(b6205):
    # zero clearance, pure radial load: the life from the element loads is (C/P)^p (exact
    # for the continuous load zone; 90 balls: within 0.5 %, 9 balls: within 3 %)
    W = jnp.array([0.0, -3000.0, 0.0])
    hard = eqx.tree_at(lambda m: m.smoothing, b6205, jnp.asarray(1e-12))
    for b, tol in ((dataclasses.replace(hard, n_elements=90), 5e-3), (hard, 0.03)):
        x = _solve(b, W)
        L10r = float(life.distribution_life(b, x[None], jnp.zeros(1)))
        L10h = float(life._hours(b, life.rating_life(b, 3000.0)))
        assert abs(L10r / L10h - 1) < tol
    # clearance shrinks the load zone: the life falls (Harris & Kotzalas: the life peaks at a
    # slight preload)
    lives = []
    for c in (-5e-6, 0.0, 20e-6):
        b = eqx.tree_at(lambda m: m.clearance, b6205, jnp.asarray(0.5 * c))
        lives.append(float(life.distribution_life(b, _solve(b, W)[None], jnp.zeros(1))))
    assert lives[2] < lives[1] and lives[0] > lives[2]


@pytest.mark.slow
def test_life_gradients_against_finite_differences(b6205):
    # L10r w.r.t. the clearance (the load zone) and L10h w.r.t. the overload (the load)
    m, g0 = 200.0, jg.G0

    def f(cr, n):
        b = eqx.tree_at(lambda m: m.clearance, b6205, cr)
        W = jnp.array([0.0, -m * g0 * (1 + n), 0.25 * m * g0 * n])
        x = _solve(b, W)
        F = b.force(x, jnp.zeros(6), 0.0)
        L10h = life._hours(b, life.rating_life(b, life.equivalent_load(b, F)))
        return life.distribution_life(b, x[None], jnp.zeros(1)), L10h

    cr, n = 10e-6, 2.0
    f = jax.jit(f)
    gc = jax.jit(jax.grad(lambda c: f(c, n)[0]))(jnp.asarray(cr))
    fdc = central_difference(lambda c: float(f(jnp.asarray(c), n)[0]), cr, 1e-8)
    np.testing.assert_allclose(float(gc), fdc, rtol=1e-4)
    assert float(gc) < 0
    gn = jax.jit(jax.grad(lambda n: f(jnp.asarray(cr), n)[1]))(jnp.asarray(n))
    fdn = central_difference(lambda n: float(f(jnp.asarray(cr), jnp.asarray(n))[1]), n, 1e-4)
    np.testing.assert_allclose(float(gn), fdn, rtol=1e-5)
    assert float(gn) < 0


def test_mission_file_errors_are_one_line(tmp_path, capsys):
    from jaxgear import cli

    bad = tmp_path / "m.toml"
    for text, key in (("[[segment]]\nname = 'a'\nhours = -1\n", "hours"),
                      ("[[segment]]\nhours = 1\nload_factor_g = [1, 2]\n", "load_factor_g"),
                      ("[[segment]]\nhours = 1\nspeed = 3\n", "unknown key"),
                      ("title = 'x'\n", "segment")):
        bad.write_text(text)
        assert cli.main(["mission", "agb_rolling", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and key in err and "m.toml" in err
