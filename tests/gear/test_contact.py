"""Tests of jaxgear.gear.contact (Hertzian contact stress, contact-line length, docs/gear-mesh.md#contact-stress)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

from jaxgear.gear import contact as Cn
from jaxgear.gear import geometry as G
from jaxgear.gear import iso6336 as I

DEG = math.pi / 180.0
MM = 1e-3
E, NU = 206e9, 0.3


def agb():
    return G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=70 * MM)


def rig(**kw):
    return G.gear_pair(
        **{"m_n": 2 * MM, "alpha_n": 20 * DEG, "beta": 0.0, "z1": 17, "z2": 42, "b": 10 * MM, **kw}
    )


@eqx.filter_jit
def _lengths_smooth(geom, phases, a_w, eps, n_pairs):
    return jax.vmap(lambda p: Cn.contact_line_length(geom, p, a_w, eps=eps, n_pairs=n_pairs))(phases)


@eqx.filter_jit
def _lengths_exact(geom, phases, a_w, n_pairs):
    return jax.vmap(lambda p: Cn.contact_line_length(geom, p, a_w, eps=0.0, n_pairs=n_pairs))(phases)


def lengths(geom, phases, a_w=None, eps=None):
    """Contact-line length over an array of phases (compiled once per geometry and mode)."""
    n = Cn.default_n_pairs(geom)
    aw = geom.a_w if a_w is None else jnp.asarray(a_w, dtype=float)
    phases = jnp.asarray(phases)
    if eps == 0.0:
        return np.asarray(_lengths_exact(geom, phases, aw, n))
    e = 0.005 * geom.p_bt if eps is None else jnp.asarray(eps, dtype=float)
    return np.asarray(_lengths_smooth(geom, phases, aw, e, n))


# ---- Hertz line contact ----------------------------------------------------------------------


def test_hertz_line_contact_against_half_width_relation():
    # Johnson §4.2: half-width a = sqrt(4 F' R / (π E*)), p0 = 2 F'/(π a); computed by hand.
    F, L, R1, R2 = 5e3, 20 * MM, 30 * MM, 60 * MM
    R = R1 * R2 / (R1 + R2)
    E_star = 1 / ((1 - NU**2) / E + (1 - 0.33**2) / 120e9)
    a = math.sqrt(4 * (F / L) * R / (math.pi * E_star))
    p0 = 2 * (F / L) / (math.pi * a)
    got = float(Cn.hertz_line_contact_stress(F, L, R, E, NU, 120e9, 0.33))
    np.testing.assert_allclose(got, p0, rtol=1e-13)
    np.testing.assert_allclose(float(Cn.effective_modulus(E, NU, E, NU)), E / (2 * (1 - NU**2)), rtol=1e-14)


def test_grad_hertz_stress_wrt_normal_force():
    f = lambda F: Cn.hertz_line_contact_stress(F, 10 * MM, 7 * MM)
    F0 = 2500.0
    d = jax.grad(f)(F0)
    fd = central_difference(lambda F: float(f(F)), F0, 1e-3)
    np.testing.assert_allclose(float(d), fd, rtol=1e-6)
    # mesh_contact_stress too (through the contact-line length)
    g = agb()
    n = Cn.default_n_pairs(g)
    h = jax.jit(lambda F: Cn.mesh_contact_stress(g, F, 0.37, n_pairs=n))
    d = jax.jit(jax.grad(h))(F0)
    fd = central_difference(lambda F: float(h(F)), F0, 1e-3)
    np.testing.assert_allclose(float(d), fd, rtol=1e-6)
    assert float(jax.grad(h)(0.0)) == 0.0 and float(h(0.0)) == 0.0
    np.testing.assert_allclose(float(h(-F0)), float(h(F0)), rtol=1e-15)  # back flank


def test_reduced_radius_at_pitch_point_by_hand():
    g = agb()
    a_w = float(g.a) + 0.2 * MM
    al_t = math.atan(math.tan(25 * DEG) / math.cos(15 * DEG))
    be_b = math.asin(math.sin(15 * DEG) * math.cos(25 * DEG))
    a = (23 + 57) * 4.25 * MM / math.cos(15 * DEG) / 2
    al_wt = math.acos(a * math.cos(al_t) / a_w)
    # transverse involute radii at the pitch point r_b tan α_wt, normal section / cos β_b
    rb1 = 23 * 4.25 * MM / math.cos(15 * DEG) / 2 * math.cos(al_t)
    rb2 = rb1 * 57 / 23
    rho1, rho2 = rb1 * math.tan(al_wt) / math.cos(be_b), rb2 * math.tan(al_wt) / math.cos(be_b)
    want = rho1 * rho2 / (rho1 + rho2)
    np.testing.assert_allclose(float(Cn.reduced_radius_at_pitch_point(g, a_w)), want, rtol=1e-12)


@pytest.mark.parametrize("x1,x2,da", [(0.0, 0.0, 0.0), (0.0, 0.0, 0.3 * MM), (0.3, 0.1, 0.0)])
def test_spur_single_pair_hertz_equals_iso_nominal(x1, x2, da):
    # Single-pair zone (L = b, Z_ε = 1): Hertz at the operating pitch point with
    # F_n = F_t/(cos α_t cos β_b) equals Z_H Z_E sqrt(F_t (u+1)/(d1 b u)) — analytically.
    g = rig(x1=x1, x2=x2)
    a_w = float(g.a_w) + da
    F_t = 1.85 / float(g.r1)  # the rig's load torque on the pinion
    F_n = F_t / math.cos(float(g.alpha_t))
    sig = float(Cn.hertz_line_contact_stress(F_n, 10 * MM, Cn.reduced_radius_at_pitch_point(g, a_w)))
    u, d1, b = 42 / 17, 2 * float(g.r1), 10 * MM
    iso = float(I.zone_factor(g, a_w)) * float(I.elasticity_factor()) * math.sqrt(F_t * (u + 1) / (d1 * b * u))
    np.testing.assert_allclose(sig, iso, rtol=1e-6)
    np.testing.assert_allclose(sig, float(I.sigma_H0(g, F_t, a_w=a_w, Z_eps=1.0, Z_beta=1.0)), rtol=1e-12)
    # with the mean length b ε_α the stress is that times ε_α^(-1/2)
    L_m = float(Cn.mean_contact_line_length(g, a_w))
    np.testing.assert_allclose(L_m, b * float(G.transverse_contact_ratio(g, a_w)), rtol=1e-14)
    sig_m = float(Cn.hertz_line_contact_stress(F_n, L_m, Cn.reduced_radius_at_pitch_point(g, a_w)))
    np.testing.assert_allclose(sig_m, iso / math.sqrt(float(G.transverse_contact_ratio(g, a_w))), rtol=1e-12)


def test_helical_mean_hertz_against_sigma_H0():
    g = agb()
    T1 = 300e3 / (1500 * 2 * math.pi / 60)
    F_t = float(I.tangential_load(g, T1))
    F_n = F_t / (math.cos(float(g.alpha_t)) * math.cos(float(g.beta_b)))
    rho = Cn.reduced_radius_at_pitch_point(g)
    sig = float(Cn.hertz_line_contact_stress(F_n, Cn.mean_contact_line_length(g), rho))
    s0 = float(I.sigma_H0(g, F_t))
    assert abs(sig / s0 - 1) < 0.10, sig / s0
    # exact identity for eps_beta >= 1 with Z_beta = 1 (Z_eps = 1/sqrt(eps_alpha) ↔ L = b ε_α/cos β_b)
    np.testing.assert_allclose(sig, float(I.sigma_H0(g, F_t, Z_beta=1.0)), rtol=1e-12)
    # for eps_beta < 1 the ISO-equivalent length reproduces sigma_H0 (Z_beta = 1) exactly
    gh = G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=30 * MM)
    sig_iso = float(Cn.hertz_line_contact_stress(F_n, Cn.iso_contact_line_length(gh), Cn.reduced_radius_at_pitch_point(gh)))
    np.testing.assert_allclose(sig_iso, float(I.sigma_H0(gh, F_t, Z_beta=1.0)), rtol=1e-12)
    assert float(Cn.iso_contact_line_length(gh)) < float(Cn.mean_contact_line_length(gh))


# ---- instantaneous contact-line length -------------------------------------------------------


def test_spur_contact_length_single_and_double_zones():
    g = rig()
    eps_a = float(g.eps_alpha)
    ph = jnp.linspace(0.0, 1.0, 4000, endpoint=False) + 0.5 / 4000
    L = lengths(g, ph, eps=0.0)
    b = 10 * MM
    assert set(np.round(L / b, 12)) == {1.0, 2.0}
    # two pairs during a fraction eps_a - 1 of the cycle
    frac_double = np.mean(np.isclose(L, 2 * b))
    np.testing.assert_allclose(frac_double, eps_a - 1, atol=1 / 4000)
    # phase 0: a pair at the pitch point C; pair j is at s_C + (φ + j) p_b and in contact
    # while s_A <= s <= s_E — counted here by hand from the closed-form points
    al, m = 20 * DEG, 2 * MM
    rb1, rb2 = 17 * MM * math.cos(al), 42 * MM * math.cos(al)
    p_b = math.pi * m * math.cos(al)
    s_C = rb1 * math.tan(al)
    s_A = 59 * MM * math.sin(al) - math.sqrt((44 * MM) ** 2 - rb2**2)
    s_E = math.sqrt((19 * MM) ** 2 - rb1**2)
    pos = s_C + (np.asarray(ph)[:, None] + np.arange(-3, 4)[None, :]) * p_b
    two = np.sum((pos >= s_A) & (pos <= s_E), axis=1) == 2
    np.testing.assert_array_equal(np.isclose(L, 2 * b), two)


def test_contact_positions_follow_pinion_kinematics_when_centre_distance_changes():
    # Independent kinematics: the pinion flank that touches at the pitch point C at phase 0
    # (nominal a_w) has its involute base point at angle inv α_0 from the line of centres
    # (pinion turning counter-clockwise, T1 at angle -α). At phase φ the pinion has turned
    # by 2πφ/z1. At the new centre distance a_w' the line of action is
    # {x : x·(cos α', -sin α') = r_b}; intersecting the involute with it (root finding) gives
    # the contact point, and the pair leaves contact when that point reaches the tip circle.
    from scipy.optimize import brentq

    g = rig()
    al0, rb, ra = 20 * DEG, float(g.rb1), float(g.ra1)
    da = 0.3 * MM
    a_w = float(g.a_w) + da
    al1 = math.acos(59 * MM * math.cos(al0) / a_w)
    inv0 = math.tan(al0) - al0

    def radius_of_contact(ph):
        psi = inv0 + 2 * math.pi * ph / 17
        def on_line(xi):
            th = psi - xi
            P = rb * np.array([math.cos(th) - xi * math.sin(th), math.sin(th) + xi * math.cos(th)])
            return P @ np.array([math.cos(al1), -math.sin(al1)]) - rb
        xi = brentq(on_line, 1e-9, 2.0)
        th = psi - xi
        return rb * math.hypot(math.cos(th) - xi * math.sin(th), math.sin(th) + xi * math.cos(th))

    ph_exit = brentq(lambda ph: radius_of_contact(ph) - ra, 0.0, 0.99)
    n = Cn.default_n_pairs(g)
    L = lambda ph: float(Cn.contact_line_length(g, ph, a_w, eps=0.0, n_pairs=n))
    np.testing.assert_allclose(L(ph_exit - 1e-6) - L(ph_exit + 1e-6), 10 * MM, rtol=1e-12)
    # the opposite sign of the Δα_wt shift would move the exit by 2 r_b Δα/p_b ≈ 0.08 cycle
    assert 2 * rb * (al1 - al0) / float(g.p_bt) > 0.05


def slicing_length(geom, phases, n_slices):
    """Independent slicing method (docs/gear-mesh.md#time-varying-mesh-stiffness): thin spur slices, each shifted by w tan β_b."""
    s_A, s_E, _ = (float(v) for v in G.contact_points(geom))
    p, b = float(geom.p_bt), float(geom.b)
    t, cb = math.tan(abs(float(geom.beta_b))), math.cos(float(geom.beta_b))
    s_C = float(geom.rb1) * math.tan(float(geom.alpha_wt))  # phase 0: pitch point, mid-face
    z = (np.arange(n_slices) + 0.5) / n_slices * b - b / 2
    out = []
    for ph in np.asarray(phases):
        count = 0
        for j in range(-10, 11):
            s = s_C + (ph + j) * p + z * t
            count += np.count_nonzero((s >= s_A) & (s <= s_E))
        out.append(count * (b / n_slices) / cb)
    return np.array(out)


def test_helical_contact_length_against_slicing():
    g = agb()
    ph = jnp.linspace(0.0, 1.0, 37, endpoint=False)
    L = lengths(g, ph, eps=0.0)
    errs = []
    for n in (200, 800):
        errs.append(np.max(np.abs(slicing_length(g, ph, n) - L)))
    b_cb = 70 * MM / math.cos(float(g.beta_b))
    # slicing error is at most a couple of slices per line end: O(1/n), shrinking with n
    assert errs[0] < 4 * b_cb / 200 and errs[1] < 4 * b_cb / 800
    assert errs[1] < errs[0]


def test_contact_length_mean_is_b_eps_alpha_over_cos_beta_b():
    for g in (agb(), rig()):
        ph = jnp.linspace(0.0, 1.0, 512, endpoint=False)
        for a_w in (float(g.a_w), float(g.a_w) + 0.2 * MM):
            L = lengths(g, ph, a_w=a_w)  # default smoothing: mean is preserved exactly
            want = float(Cn.mean_contact_line_length(g, a_w))
            np.testing.assert_allclose(L.mean(), want, rtol=1e-10)


@pytest.mark.parametrize("b_mm", [70.0, 100.0])
def test_helical_min_max_contact_length(b_mm):
    # Closed forms by counting, in units of p_bt: every contact line covers a segment of length
    # ε_β of the path, the segments start one pitch apart, and the zone is [0, ε_α]; the
    # total length is (b/(ε_β cos β_b)) × (covered measure). With the fractional parts
    # n_α, n_β of ε_α, ε_β the covered measure ranges over
    # [ε_α ε_β - min(n_α n_β, (1-n_α)(1-n_β)), ε_α ε_β + min(n_α, n_β)(1 - max(n_α, n_β))]
    # (the minimum is the DIN 3990 / Niemann L_min; b = 70 mm has n_α + n_β < 1, 100 mm > 1).
    # Compared with a fine sampling of the exact (eps = 0) piecewise-linear length.
    g = G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=b_mm * MM)
    ea, eb = float(g.eps_alpha), float(g.eps_beta)
    na, nb = ea % 1, eb % 1
    assert (na + nb < 1) == (b_mm == 70.0)
    Lb = b_mm * MM / math.cos(float(g.beta_b))
    ph = jnp.linspace(0.0, 1.0, 20001)
    L = lengths(g, ph, eps=0.0)
    L_min = Lb * (ea - min(na * nb, (1 - na) * (1 - nb)) / eb)
    L_max = Lb * (ea + min(na, nb) * (1 - max(na, nb)) / eb)
    np.testing.assert_allclose(L.min(), L_min, rtol=1e-6)
    np.testing.assert_allclose(L.max(), L_max, rtol=1e-6)


@pytest.mark.parametrize("which", ["helical", "spur"])
def test_contact_length_smoothing_converges(which):
    g = agb() if which == "helical" else rig()
    ph = jnp.linspace(0.0, 1.0, 4096, endpoint=False)
    exact = lengths(g, ph, eps=0.0)
    epss = float(g.p_bt) * np.array([0.02, 0.01, 0.005, 0.0025])
    errs = []
    for e in epss:
        Ls = lengths(g, ph, eps=e)
        # helical: sup norm (length is continuous); spur: L1 over a cycle (length jumps)
        errs.append(np.max(np.abs(Ls - exact)) if which == "helical" else np.mean(np.abs(Ls - exact)))
    slope = np.polyfit(np.log(epss), np.log(errs), 1)[0]
    assert 0.9 < slope < 1.1, (slope, errs)
    if which == "helical":
        # corner error of the softplus ramp: ε ln 2 per corner in s, over b tan β_b per face width
        bound = 2 * epss[-1] * math.log(2) / (70 * MM * math.tan(float(g.beta_b))) * 70 * MM / math.cos(float(g.beta_b))
        assert errs[-1] <= bound


def test_grad_contact_length_wrt_centre_distance():
    g = agb()
    n = Cn.default_n_pairs(g)
    f = jax.jit(lambda aw: Cn.contact_line_length(g, 0.31, aw, n_pairs=n))
    a_w = float(g.a_w) + 0.05 * MM
    d = jax.grad(f)(a_w)
    fd = central_difference(lambda aw: float(f(aw)), a_w, 1e-8)
    np.testing.assert_allclose(float(d), fd, rtol=1e-5)


def test_contact_length_under_jit_needs_static_n_pairs():
    g = agb()
    with pytest.raises(ValueError, match="n_pairs=None needs a concrete geometry"):
        eqx.filter_jit(lambda gg: Cn.contact_line_length(gg, 0.2))(g)
    n = Cn.default_n_pairs(g)
    assert n == math.ceil(float(g.eps_alpha) + float(g.eps_beta)) + 1
    L = eqx.filter_jit(lambda gg: Cn.contact_line_length(gg, 0.2, n_pairs=n))(g)
    np.testing.assert_allclose(float(L), float(Cn.contact_line_length(g, 0.2)), rtol=1e-14)


@pytest.mark.parametrize(
    "kw,msg", [({"eps": -1e-6}, r"eps=-1e-06 m: the smoothing width"), ({"n_pairs": 0}, r"n_pairs=0 must be")]
)
def test_contact_length_rejects_bad_settings(kw, msg):
    with pytest.raises(ValueError, match=msg):
        Cn.contact_line_length(agb(), 0.1, **kw)
