"""Tests of jaxgear.gear.geometry (ISO 21771 pair geometry, docs/gear-mesh.md)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

from jaxgear.gear import geometry as G

DEG = math.pi / 180.0
MM = 1e-3


def agb():
    """The accessory-gearbox pair of docs/gear-mesh.md#pair-geometry, docs/reference-cases.md#a-accessory-gearbox-stage."""
    return G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=70 * MM)


RIG = {"m_n": 2 * MM, "alpha_n": 20 * DEG, "beta": 0.0, "z1": 17, "z2": 42, "b": 10 * MM}


def rig(**kw):
    return G.gear_pair(**{**RIG, **kw})


# ---- docs/gear-mesh.md#pair-geometry worked values ------------------------------------------------------------

# (name, value printed in docs/gear-mesh.md#pair-geometry, unit factor, last printed decimal place)
WORKED = [
    ("alpha_t", 25.769, DEG, 1e-3),
    ("beta_b", 13.566, DEG, 1e-3),
    ("r1", 50.599, MM, 1e-3),
    ("r2", 125.398, MM, 1e-3),
    ("a", 175.997, MM, 1e-3),
    ("rb1", 45.567, MM, 1e-3),
    ("rb2", 112.927, MM, 1e-3),
    ("g_alpha", 17.702, MM, 1e-3),
    ("p_bt", 12.448, MM, 1e-3),
    ("eps_alpha", 1.4221, 1.0, 1e-4),
    ("eps_beta", 1.3569, 1.0, 1e-4),
]


@pytest.mark.parametrize("name,printed,unit,ulp", WORKED)
def test_model_md_worked_values(name, printed, unit, ulp):
    # Two comparisons: relative 1e-4 (the brief), and the stricter "rounds to the printed
    # digits": |value - printed| <= half a unit of the last printed decimal.
    g = agb()
    value = float(getattr(g, name)) / unit
    assert abs(value - printed) / printed < 1e-4
    assert abs(value - printed) <= 0.5 * ulp * (1 + 1e-9)


def test_reference_pair_basics():
    g = agb()
    assert float(g.a_w) == float(g.a)  # x1 + x2 = 0: default a_w is the reference a
    assert g.u == 57 / 23
    # mesh frequency at 1500 r/min: 23 * 25 Hz = 575 Hz (docs/gear-mesh.md#pair-geometry) — a z1 check
    assert g.z1 * 1500 / 60 == 575.0
    np.testing.assert_allclose(float(G.total_contact_ratio(g)), 1.4221 + 1.3569, atol=1e-4)


def test_spur_rig_textbook_values():
    g = rig()
    m, al = 2 * MM, 20 * DEG
    r1, r2 = 17 * MM, 42 * MM  # z m / 2
    rb1, rb2 = r1 * math.cos(al), r2 * math.cos(al)
    ra1, ra2 = r1 + m, r2 + m
    a = r1 + r2
    g_alpha = math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - a * math.sin(al)
    p_b = math.pi * m * math.cos(al)
    eps = g_alpha / p_b
    for got, want in [
        (g.r1, r1), (g.r2, r2), (g.rb1, rb1), (g.rb2, rb2), (g.ra1, ra1), (g.ra2, ra2),
        (g.rf1, r1 - 1.25 * m), (g.rf2, r2 - 1.25 * m), (g.a, a), (g.a_w, a), (g.p_bt, p_b),
        (g.p_n, math.pi * m), (g.alpha_t, al), (g.alpha_wt, al), (g.g_alpha, g_alpha),
        (g.eps_alpha, eps), (g.beta_b, 0.0), (g.eps_beta, 0.0), (g.m_t, m),
    ]:
        np.testing.assert_allclose(float(got), want, rtol=1e-12, atol=1e-15)
    assert 1.6 < eps < 1.7  # the well-known ε_α ≈ 1.62 of a 17/42 standard spur pair
    s_A, s_E, L = G.contact_points(g)
    np.testing.assert_allclose(float(L), a * math.sin(al), rtol=1e-12)
    np.testing.assert_allclose(float(s_A), a * math.sin(al) - math.sqrt(ra2**2 - rb2**2), rtol=1e-12)
    np.testing.assert_allclose(float(s_E), math.sqrt(ra1**2 - rb1**2), rtol=1e-12)
    rw1, rw2 = G.operating_pitch_radii(g)
    np.testing.assert_allclose([float(rw1), float(rw2)], [r1, r2], rtol=1e-12)


def test_involute_inverse_and_its_derivative():
    alphas = jnp.linspace(1 * DEG, 60 * DEG, 50)
    inv = G.involute(alphas)
    back = jax.vmap(G.inverse_involute)(inv)
    np.testing.assert_allclose(np.asarray(back), np.asarray(alphas), rtol=1e-11)  # tan α − α cancels at 1°
    y = float(G.involute(25 * DEG))
    d = jax.grad(G.inverse_involute)(y)
    np.testing.assert_allclose(float(d), 1.0 / math.tan(25 * DEG) ** 2, rtol=1e-12)
    fd = central_difference(lambda v: float(G.inverse_involute(v)), y, 1e-7)
    np.testing.assert_allclose(float(d), fd, rtol=1e-6)


def test_working_centre_distance_gives_zero_backlash():
    # x1 + x2 != 0: default a_w from inv α_wt = inv α_t + 2 tan α_n (x1+x2)/(z1+z2); at that
    # centre distance the circumferential backlash on the operating pitch circle,
    # p_wt - s_wt1 - s_wt2 (tooth thicknesses from the involute, computed here by hand), is 0.
    x1, x2 = 0.3, 0.2
    g = rig(x1=x1, x2=x2)
    m, al, z1, z2 = 2 * MM, 20 * DEG, 17, 42
    a_w = float(g.a_w)
    assert a_w > 59 * MM
    cos_wt = (59 * MM) * math.cos(al) / a_w
    al_wt = math.acos(cos_wt)
    inv = lambda t: math.tan(t) - t
    rw1, rw2 = z1 * m / 2 / cos_wt * math.cos(al), z2 * m / 2 / cos_wt * math.cos(al)

    def s_w(z, x, rw):
        r = z * m / 2
        s = m * (math.pi / 2 + 2 * x * math.tan(al))
        return 2 * rw * (s / (2 * r) + inv(al) - inv(al_wt))

    p_w = 2 * math.pi * rw1 / z1
    assert abs(p_w - s_w(z1, x1, rw1) - s_w(z2, x2, rw2)) < 1e-12
    np.testing.assert_allclose(rw1 + rw2, a_w, rtol=1e-12)


def test_contact_ratio_decreases_with_centre_distance():
    g = agb()
    a_ws = g.a + jnp.linspace(-0.2, 1.0, 13) * MM
    eps = jax.vmap(lambda aw: G.transverse_contact_ratio(g, aw))(a_ws)
    assert np.all(np.diff(np.asarray(eps)) < 0)
    # and the path of contact shrinks by exactly d(a_w sin α_wt) = a_w/√(a_w²-(rb1+rb2)²) da
    assert float(eps[0]) > 1.4221 > float(eps[-1])


def test_grad_contact_ratio_wrt_centre_distance():
    g = agb()
    a_w = float(g.a) + 0.1 * MM
    d = jax.grad(lambda aw: G.transverse_contact_ratio(g, aw))(a_w)
    fd = central_difference(lambda aw: float(G.transverse_contact_ratio(g, aw)), a_w, 1e-7)
    np.testing.assert_allclose(float(d), fd, rtol=1e-6)
    rb = float(g.rb1 + g.rb2)
    exact = -a_w / math.sqrt(a_w**2 - rb**2) / float(g.p_bt)
    np.testing.assert_allclose(float(d), exact, rtol=1e-12)


def test_backlash_change_exact_against_tooth_thicknesses():
    # Independent route: normal backlash j_bn(a_w) = (p_wt - s_wt1 - s_wt2) cos α_wt cos β_b
    # with the transverse tooth thicknesses on the operating pitch circles from the involute.
    g = agb()
    m_n, al_n, be = 4.25 * MM, 25 * DEG, 15 * DEG
    m_t = m_n / math.cos(be)
    al_t = math.atan(math.tan(al_n) / math.cos(be))
    be_b = math.asin(math.sin(be) * math.cos(al_n))
    inv = lambda t: math.tan(t) - t
    a = (23 + 57) * m_t / 2

    def j_bn(a_w):
        al_wt = math.acos(a * math.cos(al_t) / a_w)
        tot = 0.0
        for z in (23, 57):
            r = z * m_t / 2
            rw = r * math.cos(al_t) / math.cos(al_wt)
            s_t = m_t * math.pi / 2
            tot += 2 * rw * (s_t / (2 * r) + inv(al_t) - inv(al_wt))
        rw1 = 23 * m_t / 2 * math.cos(al_t) / math.cos(al_wt)
        return (2 * math.pi * rw1 / 23 - tot) * math.cos(al_wt) * math.cos(be_b)

    for da in (5e-6, 1e-4, 1e-3):
        want = j_bn(a + da) - j_bn(a)
        np.testing.assert_allclose(float(G.backlash_change(g, da)), want, rtol=1e-9)


def test_backlash_change_converges_to_linearisation():
    g = agb()
    das = 1e-3 * 0.5 ** np.arange(8)
    rel = []
    for da in das:
        ex = float(G.backlash_change(g, da))
        lin = float(G.backlash_change_linear(g, da))
        np.testing.assert_allclose(lin, 2 * da * math.sin(float(g.alpha_wt)) * math.cos(float(g.beta_b)), rtol=1e-14)
        rel.append(abs(ex - lin) / abs(lin))
    rel = np.array(rel)
    # exact = linear + O(da²): the relative difference is first order in da
    slope = np.polyfit(np.log(das), np.log(rel), 1)[0]
    assert 0.95 < slope < 1.05, slope
    # the leading coefficient, by hand: with f(a) = inv α_wt(a), f' = tan α_wt / a and
    # f'' = 1/(a² tan α_wt), so (exact - linear)/linear -> da / (2 a_w tan² α_wt)
    a_w, al = float(g.a_w), float(g.alpha_wt)
    np.testing.assert_allclose(rel[-1] / das[-1], 1 / (2 * a_w * math.tan(al) ** 2), rtol=1e-3)
    assert rel[-1] < 1e-4
    # ... and also linear in the other direction (da < 0 closes the gap)
    ex = float(G.backlash_change(g, -1e-6))
    np.testing.assert_allclose(ex, float(G.backlash_change_linear(g, -1e-6)), rtol=2e-5)  # 12.2/m · 1 µm


def test_force_components_use_operating_angles():
    g = agb()
    a_w = float(g.a) + 0.3 * MM
    F_n = 1234.0
    F_T, F_r, F_a = (float(v) for v in G.force_components(g, F_n, a_w))
    np.testing.assert_allclose(F_T**2 + F_r**2 + F_a**2, F_n**2, rtol=1e-13)
    # torque balance: F_T on the operating pitch circle = F_n cos β_b on the base circle
    rw1, _ = G.operating_pitch_radii(g, a_w)
    np.testing.assert_allclose(F_T * float(rw1), F_n * math.cos(float(g.beta_b)) * float(g.rb1), rtol=1e-13)
    # docs/gear-mesh.md form with α = α_wn, β = β_w
    al_wn = float(G.operating_normal_pressure_angle(g, a_w))
    be_w = float(G.operating_helix_angle(g, a_w))
    np.testing.assert_allclose(
        [F_T, F_r, F_a],
        [F_n * math.cos(al_wn) * math.cos(be_w), F_n * math.sin(al_wn), F_n * math.cos(al_wn) * math.sin(be_w)],
        rtol=1e-13,
    )


def test_geometry_is_traceable_and_differentiable():
    # gear_pair under vmap (checks skipped for tracers) and a gradient through construction
    bs = jnp.array([40.0, 70.0, 100.0]) * MM
    geoms_eps = jax.vmap(
        lambda b: G.overlap_ratio(
            G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=b)
        )
    )(bs)
    np.testing.assert_allclose(np.asarray(geoms_eps), np.asarray(bs) * math.sin(15 * DEG) / (math.pi * 4.25 * MM), rtol=1e-13)

    def eps_of_x(x):
        g = G.gear_pair(**{**RIG, "x1": x, "x2": 0.1})
        return G.transverse_contact_ratio(g)

    d = jax.grad(eps_of_x)(0.2)
    fd = central_difference(lambda x: float(eps_of_x(x)), 0.2, 1e-6)
    np.testing.assert_allclose(float(d), fd, rtol=1e-6)


def test_traced_small_centre_distance_raises():
    g = rig()
    with pytest.raises(Exception, match="rb1 \\+ rb2"):
        jax.jit(lambda aw: G.operating_pressure_angle(g, aw))(50 * MM)


# ---- validation: one test per check ----------------------------------------------------------


def test_rejects_contact_ratio_below_one():
    with pytest.raises(ValueError, match=r"transverse contact ratio eps_alpha=0\.878\d* < 1"):
        rig(ha=0.5)


def test_rejects_pointed_teeth():
    with pytest.raises(ValueError, match=r"pointed teeth: gear 1 .*s_an1=.* < 0\.2 m_n \(x1=1\.0\)"):
        rig(x1=1.0, x2=-1.0)


def test_rejects_pinion_undercut():
    with pytest.raises(ValueError, match=r"pinion undercut: x1=0\.0 < x_min=0\.365"):
        rig(z1=8)


def test_rejects_wheel_undercut():
    with pytest.raises(ValueError, match=r"wheel undercut: x2=-0\.3 < x_min="):
        rig(z2=12, x1=0.3, x2=-0.3)


def test_rejects_interference_at_pinion():
    with pytest.raises(ValueError, match=r"interference: wheel tip .* s_A=-.* < 0"):
        rig(z1=14, z2=200, x1=0.1, x2=-0.1)


def test_rejects_interference_at_wheel():
    with pytest.raises(ValueError, match=r"interference: pinion tip .* s_E=.* > T1T2="):
        rig(z1=200, z2=14, x1=-0.1, x2=0.1)


def test_rejects_tip_inside_base_circle():
    with pytest.raises(ValueError, match=r"x1=-1\.6: tip radius ra1=.* inside the base circle"):
        rig(x1=-1.6, x2=1.6)


def test_rejects_centre_distance_below_base_radii():
    with pytest.raises(ValueError, match=r"a_w = 50 mm gives \|cos alpha_wt\| = 1\.1\d* > 1: .* >= rb1 \+ rb2 = \d+\.\d+ mm"):
        rig(a_w=50 * MM)


def test_rejects_centre_distance_without_tip_clearance():
    with pytest.raises(ValueError, match=r"a_w = 58\.4 mm: .*tip/root clearance c = -\d\.\d+ mm < 0"):
        rig(a_w=(59 - 0.6) * MM)


@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"z1": 0}, r"z1=0 must be an integer"),
        ({"z2": -3}, r"z2=-3 must be an integer"),
        ({"m_n": 0.0}, r"m_n=0\.0 m: the normal module must be > 0"),
        ({"m_n": -2e-3}, r"m_n=-0\.002 m"),
        ({"alpha_n": 20.0}, r"alpha_n=20\.0 rad .*must be in \(0, 45 deg\)"),
        ({"alpha_n": 0.0}, r"alpha_n=0\.0 rad"),
        ({"beta": 50 * DEG}, r"beta=0\.87\d* rad \(50 deg\): \|beta\| must be < 45 deg"),
        ({"b": 0.0}, r"b=0\.0 m: the face width must be > 0"),
        ({"b": -1e-3}, r"b=-0\.001 m"),
        ({"ha": 0.0}, r"ha=0\.0"),
        ({"hf": -1.0}, r"hf=-1\.0"),
        ({"rho_f": -0.1}, r"rho_f=-0\.1"),
        ({"a_w": -0.1}, r"a_w = -100 mm"),
    ],
)
def test_rejects_bad_inputs(kw, msg):
    with pytest.raises(ValueError, match=msg):
        rig(**kw)


def test_valid_pairs_pass_and_check_can_be_skipped():
    rig()  # the centrifuge-rig pair (z1 = 17, x = 0: slight theoretical undercut only)
    agb()
    rig(a_w=59.5 * MM)  # opened centre distance, still eps_alpha > 1
    g = rig(ha=0.5, check=False)
    assert float(g.eps_alpha) < 1.0
    x_min, x_prac = G.undercut_limit(rig(), 1)
    # DIN 3960 theoretical limit for 17 teeth, 20°, h_aP0 = 1.25, ρ_aP0 = 0.38, by hand
    want = 1.25 - 0.38 * (1 - math.sin(20 * DEG)) - 17 * math.sin(20 * DEG) ** 2 / 2
    np.testing.assert_allclose(float(x_min), want, rtol=1e-12)
    assert float(x_prac) < 0.0 < float(x_min)


def test_direct_construction_checks_tooth_numbers():
    f = jnp.asarray
    fields = {k: f(v) for k, v in {"m_n": 2e-3, "alpha_n": 0.35, "beta": 0.0, "b": 0.01, "x1": 0.0, "x2": 0.0,
                                        "ha": 1.0, "hf": 1.25, "rho_f": 0.38, "a_w": 0.059}.items()}
    G.GearPairGeometry(**fields, z1=17, z2=42)
    with pytest.raises(ValueError, match=r"z2=0 must be an integer number of teeth >= 1"):
        G.GearPairGeometry(**fields, z1=17, z2=0)


def test_tip_and_root_diameters_as_drawn():
    # the defaults are the basic rack's, exactly; giving those same diameters changes nothing
    g0 = rig()
    g1 = rig(d_a1=2 * float(g0.ra1), d_a2=2 * float(g0.ra2), d_f1=2 * float(g0.rf1),
             d_f2=2 * float(g0.rf2))
    for name in ("ra1", "ra2", "rf1", "rf2", "g_alpha", "eps_alpha"):
        assert float(getattr(g1, name)) == float(getattr(g0, name))
    # a pinion tip shortened by 0.2 m: ε_α by hand from the shortened r_a1
    m, al = 2 * MM, 20 * DEG
    r1, r2 = 17 * MM, 42 * MM
    rb1, rb2 = r1 * math.cos(al), r2 * math.cos(al)
    ra1, ra2 = r1 + 0.8 * m, r2 + m
    g_alpha = math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - (r1 + r2) * math.sin(al)
    gs = rig(d_a1=2 * ra1, d_f2=2 * (r2 - 1.3 * m))
    np.testing.assert_allclose(float(gs.ra1), ra1, rtol=1e-15)
    np.testing.assert_allclose(float(gs.rf2), r2 - 1.3 * m, rtol=1e-15)
    np.testing.assert_allclose(float(gs.eps_alpha), g_alpha / (math.pi * m * math.cos(al)), rtol=1e-12)
    # differentiable in the given tip diameter: d g_α / d d_a1 = (r_a1 / √(r_a1² − r_b1²)) / 2
    dg = jax.grad(lambda d: G.path_of_contact(rig(d_a1=d)))(2 * ra1)
    np.testing.assert_allclose(float(dg), 0.5 * ra1 / math.sqrt(ra1**2 - rb1**2), rtol=1e-10)


@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"d_a1": -1.0}, r"d_a1=-1\.0 m: a given tip/root diameter must be > 0"),
        ({"d_f2": 0.2}, r"gear 2: root diameter d_f2=0\.2 m must be smaller than the tip"),
    ],
)
def test_rejects_bad_diameters(kw, msg):
    with pytest.raises(ValueError, match=msg):
        rig(**kw)
