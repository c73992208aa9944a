"""Rolling-element bearings (docs/bearings.md): Hertz contact against the exact Hertz solution,
load–deflection against closed forms and the published Stribeck/Sjövall load-distribution
integrals (Harris & Kotzalas), stiffness against jax.jacfwd and a finite difference, the
zero-clearance linearisation, clearance and contact loss, the ε → 0 convergence of the
smoothing, the varying-compliance line in a spectrum, bad input, the case file.
"""

import dataclasses
import itertools

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

import jaxgear as jg
from jaxgear import rolling

Z0 = jnp.zeros(6)
# jitted once per bearing structure (kind, Z): the eager op-by-op dispatch is slower
_force = eqx.filter_jit(lambda b, x: b.force(x, Z0, 0.0))
_lin = eqx.filter_jit(lambda b, x: b.linearise(x))


def _spec(cls=jg.BallBearing, **kw):
    # residual_stiffness = 0: the pure contact model for the closed forms
    base = {"name": "b", "shaft": "driving", "shaft_node": "n", "casing_node": "c",
            "residual_stiffness": 0.0}
    base.update(kw)
    return cls(**base)


def _element(cls=jg.BallBearing, **kw):
    return _spec(cls, **kw).element(shaft_dofs=tuple(range(6)), casing_dofs=None)


def _x(ux=0.0, uy=0.0, uz=0.0, tx=0.0, ty=0.0):
    return jnp.array([ux, uy, uz, tx, ty, 0.0])


def _hard(b):
    """The same bearing with a (practically) unsmoothed contact: ε = 1e-12 m."""
    return _set(b, smoothing=1e-12)


def _set(b, **kw):
    for k, v in kw.items():
        b = eqx.tree_at(lambda m, k=k: getattr(m, k), b, jnp.asarray(float(v)))
    return b


def _sjovall(eps, n):
    """Harris & Kotzalas' radial integral J_r(ε) = (1/2π)∫ [1 − (1 − cos ψ)/(2ε)]^n cos ψ dψ."""
    pl = np.arccos(max(-1.0, 1.0 - 2.0 * eps))
    f = lambda p: (1.0 - (1.0 - np.cos(p)) / (2.0 * eps)) ** n * np.cos(p)
    return quad(f, -pl, pl)[0] / (2.0 * np.pi)


def _exact_hertz(rho, E_eff):
    """Exact Hertz point-contact constant from the complete elliptic integrals."""
    r1x, r1y, r2x, r2y = (float(r) for r in rho)
    Rx, Ry = 1 / (r1x + r2x), 1 / (r1y + r2y)
    f = lambda m: (ellipe(m) / (1 - m) - ellipk(m)) / (ellipk(m) - ellipe(m)) - Ry / Rx
    m = brentq(f, 1e-12, 1 - 1e-14)
    k, R = 1 / np.sqrt(1 - m), Rx * Ry / (Rx + Ry)
    return np.pi * k * E_eff * np.sqrt(2 * ellipe(m) * R / 9) / ellipk(m) ** 1.5


@pytest.fixture(scope="module")
def ball0():
    return _hard(_element(designation="6205"))


@pytest.fixture(scope="module")
def ball_c():
    return _element(designation="6205", clearance=20e-6)  # diametral: c_r = 10 µm


# ------------------------------------------------------------------------ contact constants
def test_hertz_constant_against_the_exact_solution():
    E = 208e9 / 0.91
    # sphere on a flat: the classical closed form Q = (4/3) E* √R δ^{3/2}, E* = E'/2
    D = 10e-3
    np.testing.assert_allclose(_exact_hertz((2 / D, 2 / D, 1e-12, 0.0), E),
                               (2 / 3) * E * np.sqrt(D / 2), rtol=1e-9)
    # ball in a groove (6205 and 6209-like geometry): the Hamrock–Brewe approximation of the
    # model is within 2.5 % of the exact Hertz constant
    for D, dm, f in ((7.938e-3, 38.5e-3, 0.52), (12.7e-3, 65e-3, 0.52), (5e-3, 30e-3, 0.57)):
        for inner, fr in ((True, f), (False, f + 0.01)):
            rho = rolling._curvatures(D, dm, fr, 0.0, inner)
            K = float(rolling.hertz_point_constant(rho, E))
            assert abs(K / _exact_hertz(rho, E) - 1) < 0.025


def test_stored_contact_constant_follows_the_geometry(ball0):
    np.testing.assert_allclose(float(ball0.K_n), float(ball0.contact_constant()), rtol=1e-14)
    big = eqx.tree_at(lambda b: (b.element_diameter, b.pitch_diameter), ball0,
                      (ball0.element_diameter * 1.21, ball0.pitch_diameter * 1.21)).with_geometry()
    # geometric similarity: K ∝ √(size) (all curvatures ∝ 1/size)
    np.testing.assert_allclose(float(big.K_n) / float(ball0.K_n), 1.1, rtol=1e-12)


def test_line_contact_constant_is_palmgrens():
    # Palmgren (Harris & Kotzalas): δ = 3.84e-5 Q^0.9 / L^0.8 per contact (mm, N), steel
    L, Q = 10.0, 2000.0
    d_mm = 3.84e-5 * Q**0.9 / L**0.8
    K = float(rolling.line_contact_constant(L * 1e-3, 206e9 / 0.91))
    np.testing.assert_allclose(K * (2 * d_mm * 1e-3) ** (10 / 9), Q, rtol=2e-3)


# --------------------------------------------------------------------------- load–deflection
def test_ball_zero_clearance_load_deflection_closed_form(ball0):
    b = ball0
    Kn = float(b.contact_constant())
    psi = np.asarray(b.angles(0.0))
    for d in (2e-6, 10e-6, 30e-6):
        F = np.asarray(_force(b, _x(ux=d)))
        c = np.cos(psi)
        # the exact discrete sum: each ball at δ cos ψ_j, Q = K_n δ^{3/2}
        Fx = Kn * d**1.5 * np.sum(np.where(c > 0, c, 0) ** 2.5)
        np.testing.assert_allclose(F[0], Fx, rtol=1e-6)
        assert abs(F[1]) < 1e-9 * Fx and abs(F[2]) < 1e-9 * Fx
    # Stribeck: Q_max = 4.37 F_r / Z (published, zero clearance); 9 balls: within 1 %
    Fr = float(_force(b, _x(ux=10e-6))[0])
    Qmax = float(jnp.max(b.element_loads(_x(ux=10e-6))))
    assert abs(Qmax / (4.37 * Fr / b.n_elements) - 1) < 0.01


@pytest.mark.parametrize("eps", [0.2, 0.3, 0.5, 0.8])
def test_ball_with_clearance_matches_the_sjovall_integral(ball0, eps):
    # many balls (the integral's limit): F_r = Z Q_max J_r(ε), ε = (1 − c_r/δ_r)/2; the
    # published values (Harris & Kotzalas, table of J_r): 0.1590, 0.1892, 0.2288, 0.2559
    published = {0.2: 0.1590, 0.3: 0.1892, 0.5: 0.2288, 0.8: 0.2559}
    assert abs(_sjovall(eps, 1.5) - published[eps]) < 5e-5
    # ε > 0.5: a preload (negative clearance); the bearing at δ_r = 10 µm
    dr = 10e-6
    cr = dr * (1 - 2 * eps)
    b = _set(dataclasses.replace(ball0, n_elements=90), clearance=cr)
    F = float(_force(b, _x(ux=dr))[0])
    Qmax = float(b.contact_constant()) * (dr - cr) ** 1.5
    np.testing.assert_allclose(F / (90 * Qmax), published[eps], rtol=2e-3)


@pytest.mark.slow  # compiles several bearing structures (fast-tier budget)
def test_roller_load_deflection_and_no_axial_load():
    b = _hard(_element(jg.RollerBearing, designation="NU205"))
    Kn = float(b.contact_constant())
    c = np.cos(np.asarray(b.angles(0.0)))
    d = 15e-6
    F = np.asarray(_force(b, _x(ux=d, uz=5e-6)))
    np.testing.assert_allclose(F[0], Kn * d ** (10 / 9) * np.sum(np.where(c > 0, c, 0) ** (19 / 9)),
                               rtol=1e-6)
    assert F[2] == 0.0  # NU: no flanges, no axial load
    # published line-contact integral at zero clearance (many rollers): J_r(0.5) = 0.2453
    # (Harris & Kotzalas, exponent 1.1); with the exponent 10/9: 0.2448
    many = dataclasses.replace(b, n_elements=90)
    Fr = float(_force(many, _x(ux=d))[0])
    np.testing.assert_allclose(Fr / (90 * Kn * d ** (10 / 9)), _sjovall(0.5, 10 / 9), rtol=2e-3)
    assert abs(_sjovall(0.5, 1.1) - 0.2453) < 2e-4
    # flanged (NUP): an axial load, both directions
    nup = _hard(_element(jg.RollerBearing, designation="NU205", flanged=True))
    Fp, Fm = _force(nup, _x(uz=5e-6)), _force(nup, _x(uz=-5e-6))
    assert float(Fp[2]) > 0 and float(Fm[2]) == pytest.approx(-float(Fp[2]), rel=1e-9)


def test_contact_angle_changes_under_axial_load():
    # deep-groove ball bearing with clearance under a pure axial displacement: the contact
    # angle rises from the free contact angle cos α_f = 1 − c_r/A0 (Harris & Kotzalas), and
    # F_a = Z K_n A0^{3/2} sin α (cos α_f / cos α − 1)^{3/2}
    b = _hard(_element(designation="6205", clearance=20e-6))
    A0, cr, Z, Kn = float(b.A0), 10e-6, b.n_elements, float(b.contact_constant())
    af = np.arccos(1 - cr / A0)
    for z in (1.1 * A0 * np.sin(af), 2.0 * A0 * np.sin(af)):
        Fa = float(_force(b, _x(uz=z))[2])
        a = np.arctan2(z, A0 - cr)
        expect = Z * Kn * A0**1.5 * np.sin(a) * (np.cos(af) / np.cos(a) - 1) ** 1.5
        np.testing.assert_allclose(Fa, expect, rtol=1e-6)
        assert a > af
    assert float(_force(b, _x(uz=0.9 * A0 * np.sin(af)))[2]) < 1e-6  # inside the play


# -------------------------------------------------------------------------------- stiffness
@pytest.mark.slow  # compiles several bearing structures (fast-tier budget)
def test_stiffness_against_jacfwd_and_finite_difference():
    b = _element(designation="6205", clearance=10e-6, contact_angle=np.radians(15.0))
    x0 = _x(ux=12e-6, uy=-4e-6, uz=8e-6, tx=1e-4, ty=-2e-4)
    K, C = _lin(b, x0)
    Kj = jax.jit(jax.jacfwd(lambda x: b.force(x, Z0, 0.0)))(x0)
    np.testing.assert_allclose(np.asarray(K), np.asarray(Kj), rtol=0, atol=1e-12 * float(K[0, 0]))
    # central differences, column by column
    for i, h in enumerate((1e-9, 1e-9, 1e-9, 1e-7, 1e-7)):
        e = jnp.zeros(6).at[i].set(h)
        fd = (_force(b, x0 + e) - _force(b, x0 - e)) / (2 * h)
        np.testing.assert_allclose(np.asarray(K[:, i]), np.asarray(fd), rtol=1e-5,
                                   atol=1e-6 * float(jnp.max(jnp.abs(K[:, i]))))
    # coupled radial/axial/tilt response, and a symmetric tangent (a contact potential)
    assert abs(float(K[0, 2])) > 1e-2 * float(K[0, 0]) and abs(float(K[2, 4])) > 0
    np.testing.assert_allclose(np.asarray(K), np.asarray(K.T), rtol=0, atol=1e-9 * float(K[0, 0]))
    # the documented damping: β times the contact part of the stiffness (positive definite
    # on the loaded directions)
    assert float(C[0, 0]) > 0 and float(C[0, 0]) < float(b.damping_time) * float(K[0, 0]) * 1.5


def test_zero_clearance_small_load_is_the_linearisation(ball0):
    b = ball0
    # a power law with zero clearance: k_r = dF_r/dδ_r = (3/2) F_r/δ_r exactly
    for d in (1e-6, 5e-6):
        F = float(_force(b, _x(ux=d))[0])
        K, _ = _lin(b, _x(ux=d))
        np.testing.assert_allclose(float(K[0, 0]), 1.5 * F / d, rtol=1e-6)
    # a small load about a loaded state: the linear bearing with the tangent reproduces
    # the nonlinear response to second order (error ratio ~ h for step h)
    x0 = _x(ux=3e-6)
    K, _ = _lin(b, x0)
    errs = []
    for h in (1e-8, 1e-9):
        dx = _x(ux=h, uy=0.5 * h, uz=0.2 * h)
        dF = _force(b, x0 + dx) - _force(b, x0)
        errs.append(float(jnp.linalg.norm(dF - K @ dx) / jnp.linalg.norm(K @ dx)))
    assert errs[0] < 1e-2 and errs[1] < 0.2 * errs[0]


def test_clearance_zero_load_stiffness_and_contact_loss(ball_c):
    b = ball_c
    K0, _ = _lin(b, Z0)
    x = _x(ux=20e-6)
    K1, _ = _lin(b, x)
    assert float(K0[0, 0]) < 1e-3 * float(K1[0, 0])
    Q = np.asarray(b.element_loads(x))
    c = np.cos(np.asarray(b.angles(0.0)))
    assert np.all(Q[c < 0] < 1e-9 * Q.max())  # the unloaded side has lost contact
    assert np.all(Q[c > 0.9] > 0.1 * Q.max())
    # the folded linearisation is positive on the carried directions (a usable basis)
    assert np.all(np.diag(np.asarray(b.K_fold))[:5] > 0)


def test_smoothing_converges_as_eps_goes_to_zero(ball_c):
    # one ball (ψ = 40°) exactly at the contact boundary, the worst case of the smoothing
    x = _x(ux=10e-6 / np.cos(np.radians(40.0)))
    ref = _set(ball_c, smoothing=1e-14)
    F_ref = np.asarray(_force(ref, x))[:3]
    delta, _, K = ref.contacts(x, 0.0)
    dp = np.maximum(np.asarray(delta), 0.0)
    errs = []
    for eps in (4e-7, 1e-7, 2.5e-8, 6.25e-9):
        F = np.asarray(_force(_set(ball_c, smoothing=eps), x))[:3]
        err = np.linalg.norm(F - F_ref)
        # softplus overestimates [δ]_+ by at most ε ln 2: the bound on the load error
        bound = np.sum(np.asarray(K) * ((dp + eps * np.log(2)) ** 1.5 - dp**1.5))
        assert 0 < err <= bound * (1 + 1e-9)
        errs.append(err / np.linalg.norm(F_ref))
    assert errs[0] < 0.05 and all(b < 0.5 * a for a, b in itertools.pairwise(errs))
    assert errs[-1] < 1e-3


# ------------------------------------------------------------------ varying compliance line
@pytest.mark.slow  # compiles several bearing structures (fast-tier budget)
def test_varying_compliance_line_in_a_spectrum():
    """A rigid 2-kg journal on one ball bearing (with clearance) under a 2 kN load along −y,
    the shaft at 6000 r/min: the displacement spectrum has its line at Z f_cage."""
    spec = _spec(designation="6205", clearance=20e-6, psi0=0.0)
    b = spec.element(shaft_dofs=tuple(range(6)), casing_dofs=None).with_shaft_speed(
        2 * np.pi * 100.0)
    m, W = 2.0, 2000.0
    f_bp = b.n_elements * float(b.cage_speed) / (2 * np.pi)
    # static start (x, y), then the journal moves in the plane
    y_s = -brentq(lambda y: float(_force(b, _x(uy=-y))[1]) + W, 1e-6, 1e-4)

    def rhs(t, s, args):
        x = _x(ux=s[0], uy=s[1])
        F = b.force(x, _x(ux=s[2], uy=s[3]), t)
        return jnp.array([s[2], s[3], -F[0] / m, (-F[1] - W) / m])

    T = 0.2
    ts = jnp.linspace(0.1, T, 4001)
    sol = dfx.diffeqsolve(dfx.ODETerm(rhs), dfx.Tsit5(), 0.0, T, 1e-6,
                          jnp.array([0.0, y_s, 0.0, 0.0]), saveat=dfx.SaveAt(ts=ts),
                          stepsize_controller=dfx.PIDController(rtol=1e-8, atol=1e-12),
                          max_steps=200000)
    y = np.asarray(sol.ys[:, 1])
    y = (y - y.mean()) * np.hanning(y.size)
    spec_y = np.abs(np.fft.rfft(y))
    f = np.fft.rfftfreq(y.size, float(ts[1] - ts[0]))
    peak = f[1 + np.argmax(spec_y[1:])]
    assert abs(peak - f_bp) <= 1.5 * (f[1] - f[0])
    assert 300 < f_bp < 400  # 9 balls, 100 Hz shaft: 9 · 40 Hz ≈ 357 Hz


# ----------------------------------------------------------------------- input and catalogue
@pytest.mark.parametrize("kw, field", [
    ({"designation": "6299"}, "designation"),
    ({"designation": "NU205"}, "designation"),  # a roller bearing as type "ball"
    ({"n_elements": 30, "element_diameter": 8e-3, "pitch_diameter": 40e-3, "dynamic_load_rating": 1e4,
          "static_load_rating": 5e3}, "n_elements"),  # 30 balls do not fit
    ({"designation": "6205", "element_diameter": -1e-3}, "element_diameter"),
    ({"designation": "6205", "osculation_inner": 0.49}, "osculation_inner"),
    ({"n_elements": 9, "element_diameter": 8e-3, "pitch_diameter": 40e-3}, "dynamic_load_rating"),
])
def test_bad_input_names_the_field(kw, field):
    with pytest.raises(jg.CaseError, match=rf"BallBearing\.{field} = ") as e:
        _spec(**kw)
    assert "\n" not in str(e.value)


def test_catalogue_designation_in_a_case_file(tmp_path):
    from jaxgear.bearing_catalogue import lookup

    e = lookup("6205")
    assert (e["d"], e["D"], e["C"], e["C0"], e["Z"]) == (25e-3, 52e-3, 14.8e3, 7.8e3, 9)
    assert lookup("NU 205")["kind"] == "roller"
    case = jg.cases.get("agb")
    bs = list(case.bearings)
    bs[0] = jg.BallBearing(name=bs[0].name, shaft=bs[0].shaft, shaft_node=bs[0].shaft_node,
                           casing_node=bs[0].casing_node, designation="6205", clearance=10e-6)
    p = tmp_path / "c.toml"
    jg.save_case(dataclasses.replace(case, bearings=tuple(bs)), p)
    text = p.read_text()
    assert 'type = "ball"' in text and 'designation = "6205"' in text and "clearance_um = 10" in text
    back = jg.load_case(p)
    assert back.bearings[0] == bs[0]
    bad = text.replace('designation = "6205"', 'designation = "6305x"')
    p.write_text(bad)
    with pytest.raises(jg.CaseError, match="designation") as err:
        jg.load_case(p)
    assert "did you mean '6305'" in str(err.value)
