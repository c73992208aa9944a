"""The run-time form of the rolling bearings (docs/bearings.md): the vectorised contact
kernel against the per-contact formulas written out independently, the one element for all
rolling bearings against one element per bearing, and the cage speed following the model's
one stored speed."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.gearbox import BearingCoupling, model_bearings, nonlinear_elements
from jaxgear.rolling import RollingBearingSet


@eqx.filter_jit
def _force(b, q, qd, t):
    return b.force(q, qd, t)


@eqx.filter_jit
def _reference_force(b, q, qd, t):
    """F_b from `contacts` (δ, ∂δ/∂x, K per contact) with jax.nn.softplus/sigmoid and `**`."""
    delta, G, K = b.contacts(q, t)
    n, eps = b.exponent, b.smoothing
    dp = jnp.maximum(eps * jax.nn.softplus(delta / eps), 1e-200)
    Q = K * dp**n
    k = n * K * dp ** (n - 1.0) * jax.nn.sigmoid(delta / eps)
    return G.T @ (Q + b.damping_time * k * (G @ qd)) + b.K_res * q


def _spec(kind, **kw):
    cls = jg.BallBearing if kind == "ball" else jg.RollerBearing
    return cls(name="b", shaft="driving", shaft_node="j", casing_node="c", **kw)


SPECS = [("ball", {"designation": "6208", "clearance": 10e-6, "contact_angle": 0.2}),
         ("roller", {"designation": "NU208", "clearance": 20e-6}),
         ("roller", {"designation": "NU210", "clearance": 20e-6, "flanged": True})]


def _bearings(layout):
    """The SPECS bearings on the given (journal DOFs, bore DOFs or None) layout."""
    return [_spec(kind, **kw).element(shaft_dofs=j, casing_dofs=c).with_shaft_speed(300.0 + 50 * i)
            for i, ((kind, kw), (j, c)) in enumerate(zip(SPECS, layout))]


_R = lambda a: tuple(range(a, a + 6))


@pytest.mark.parametrize("i", range(len(SPECS)))
def test_kernel_equals_the_per_contact_formulas(i):
    b = _bearings([(_R(0), None)] * 3)[i]
    rng = np.random.default_rng(i)
    scale = np.array([2e-5, 2e-5, 2e-5, 2e-4, 2e-4, 1e-3])
    # displacements of a few clearances: open and loaded contacts, far-open ones (x < -400)
    for _ in range(4):
        q = jnp.asarray(rng.normal(size=6) * scale)
        qd = jnp.asarray(rng.normal(size=6) * 1e-3)
        t = float(rng.uniform(0.0, 0.01))
        F, F0 = _force(b, q, qd, t), _reference_force(b, q, qd, t)
        assert float(jnp.max(jnp.abs(F - F0))) <= 1e-12 * float(jnp.max(jnp.abs(F0)))
    K = jax.jacfwd(lambda x: _force(b, x, jnp.zeros(6), 0.003))(q)
    K0 = jax.jacfwd(lambda x: _reference_force(b, x, jnp.zeros(6), 0.003))(q)
    assert float(jnp.max(jnp.abs(K - K0))) <= 1e-10 * float(jnp.max(jnp.abs(K0)))


@pytest.mark.slow  # 16 s on the loaded 2-core machine (three reference linearisations)
def test_one_element_for_all_bearings_equals_one_per_bearing():
    # two bearings to a casing, one (the middle one) to rigid ground
    bs = _bearings([(_R(0), _R(6)), (_R(12), None), (_R(18), _R(24))])
    s = RollingBearingSet.of(bs)
    n = 30
    rng = np.random.default_rng(7)
    q = jnp.asarray(rng.normal(size=n) * 1e-5)
    qd = jnp.asarray(rng.normal(size=n) * 1e-3)
    F = jnp.zeros(n).at[np.asarray(s.dofs)].add(s.generalized_force(0.004, q[np.asarray(s.dofs)],
                                                                   qd[np.asarray(s.dofs)], 1.0))
    F0 = jnp.zeros(n)
    for b in bs:
        K0, C0 = b.fold_linearisation()
        e = BearingCoupling(bearing=b, K0=K0, C0=C0, dofs=b.dofs)
        d = np.asarray(b.dofs)
        F0 = F0.at[d].add(e.generalized_force(0.004, q[d], qd[d], 1.0))
    assert float(jnp.max(jnp.abs(F - F0))) <= 1e-12 * float(jnp.max(jnp.abs(F0)))


@pytest.fixture(scope="module")
def rigid_rolling():
    case = dataclasses.replace(jg.cases.agb_rolling(), casing=jg.RigidCasing())
    return case, jg.build(case)


@pytest.mark.slow  # ~80 s on the loaded 2-core machine (two AGB builds, three statics)
def test_cage_speed_follows_tree_at_on_the_speed(rigid_rolling):
    case, model = rigid_rolling
    w = float(model.speed)
    m2 = eqx.tree_at(lambda m: m.speed, model, jnp.asarray(1.5 * w))
    # against a model built at 1.5x the speed
    op = dataclasses.replace(case.operating, speed=1.5 * case.operating.speed)
    built = jg.build(dataclasses.replace(case, operating=op))
    for b2, bb, b1 in zip(model_bearings(m2), built.bearings, model_bearings(model)):
        assert float(b2.cage_speed) == pytest.approx(float(bb.cage_speed), rel=1e-14)
        assert float(b2.shaft_speed) == pytest.approx(float(bb.shaft_speed), rel=1e-14)
        assert float(b2.cage_speed) == pytest.approx(1.5 * float(b1.cage_speed), rel=1e-14)
    # the run-time element and the lives see it too
    (s,) = [e for e in nonlinear_elements(m2, runtime=True) if isinstance(e, RollingBearingSet)]
    np.testing.assert_allclose(np.asarray(s.table.omega),
                               [float(built.bearings[i].cage_speed) for i in s.position], rtol=1e-14)
    man = jg.LevelFlight(0.0)
    L1, L2 = jg.static_life(model, man), jg.static_life(m2, man)
    # same static loads (the speed enters the statics only through the torque P/Ω): the
    # life in hours scales as 1/speed at equal revolutions; checked against the rebuilt model
    Lb = jg.static_life(built, man)
    for k in L1:
        if k.endswith("_L10h"):
            assert float(L2[k]) == pytest.approx(float(Lb[k]), rel=1e-9)


def test_vectorised_log_and_log1p_to_round_off():
    """The kernel's series for `ln v` and `ln(1 + e)` (rolling._log_normal, _two_atanh)
    against NumPy's, to a few ulps, over the whole range the contact law uses, with their
    derivatives."""
    from jaxgear.rolling import _log_normal, _two_atanh

    rng = np.random.default_rng(3)
    v = np.concatenate([10.0 ** rng.uniform(-300, 300, 4000), [1e-200, 0.5, 1.0, 2.0, np.sqrt(2.0),
                        np.nextafter(np.sqrt(2.0), 2.0), 1.0 + 1e-15, 1.0 - 1e-16]])
    L = np.asarray(jax.jit(_log_normal)(jnp.asarray(v)))
    np.testing.assert_allclose(L, np.log(v), rtol=4e-16, atol=1e-300)
    e = np.concatenate([np.exp(-rng.uniform(0.0, 400.0, 4000)), [0.0, 1.0, 1e-300]])
    L1 = np.asarray(jax.jit(lambda e: _two_atanh(e / (2.0 + e)))(jnp.asarray(e)))
    np.testing.assert_allclose(L1, np.log1p(e), rtol=4e-16, atol=0.0)
    dv = jax.vmap(jax.grad(_log_normal))(jnp.asarray(v[:50]))
    np.testing.assert_allclose(np.asarray(dv), 1.0 / v[:50], rtol=1e-15)
    de = jax.vmap(jax.grad(lambda e: _two_atanh(e / (2.0 + e))))(jnp.asarray(e[:50]))
    np.testing.assert_allclose(np.asarray(de), 1.0 / (1.0 + e[:50]), rtol=1e-15)


@pytest.mark.slow  # eight compilations per bearing (fast-tier budget)
@pytest.mark.parametrize("i", [0, 2])
def test_custom_derivative_of_the_force_equals_the_plain_one(i):
    """RollingBearing.force's forward derivative (6×6 tangents times the tangent) against
    differentiating the kernel itself: a Jacobian over more DOFs than six (forward and
    reverse), a parameter gradient (clearance), the time derivative."""
    from jaxgear.rolling import _force_plain

    b = _bearings([(_R(0), None)] * 3)[i]
    rng = np.random.default_rng(11 + i)
    A = jnp.asarray(rng.normal(size=(12, 18)) * 1e-5)  # 18 model DOFs -> (x, xdot)
    y = jnp.asarray(rng.normal(size=18))
    t = 0.0021
    fs = {k: (lambda y, b=b, f=f: f(b, (A @ y)[:6], 1e2 * (A @ y)[6:], t))
          for k, f in (("custom", lambda b, x, v, t: b.force(x, v, t)), ("plain", _force_plain))}
    Jf = {k: jax.jit(jax.jacfwd(f))(y) for k, f in fs.items()}
    Jr = {k: jax.jit(jax.jacrev(f))(y) for k, f in fs.items()}
    scale = float(jnp.max(jnp.abs(Jf["plain"])))
    for J in (Jf, Jr):
        assert float(jnp.max(jnp.abs(J["custom"] - J["plain"]))) <= 1e-12 * scale
    x, v = (A @ y)[:6], 1e2 * (A @ y)[6:]
    g = {k: jax.jit(jax.grad(lambda c, f=f: jnp.sum(f(eqx.tree_at(lambda m: m.clearance, b, c),
                                                      x, v, t) ** 2)))(b.clearance)
         for k, f in (("custom", lambda b, x, v, t: b.force(x, v, t)), ("plain", _force_plain))}
    assert float(g["custom"]) == pytest.approx(float(g["plain"]), rel=1e-12)
    dt = {k: jax.jit(jax.jacfwd(lambda t, f=f: f(b, x, v, t)))(jnp.asarray(t))
          for k, f in (("custom", lambda b, x, v, t: b.force(x, v, t)), ("plain", _force_plain))}
    np.testing.assert_allclose(np.asarray(dt["custom"]), np.asarray(dt["plain"]), rtol=1e-12,
                               atol=1e-12 * float(jnp.max(jnp.abs(dt["plain"]))))
