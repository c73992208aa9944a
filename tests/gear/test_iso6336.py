"""Tests of jaxgear.gear.iso6336 (ISO 6336-1 method B stiffness, ISO 6336-2 σ_H0)."""

import math

import jax
import numpy as np
import pytest

from jaxgear.gear import geometry as G
from jaxgear.gear import iso6336 as I

DEG = math.pi / 180.0
MM = 1e-3
N_PER_MM_UM = 1e9  # 1 N/(mm·µm) in N/m²

# ISO 6336-1 Table 9 (method B), typed in here again from the standard, not from the code
C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)


def spur(z1=20, z2=40, x1=0.0, x2=0.0, **kw):
    return G.gear_pair(
        m_n=3 * MM, alpha_n=20 * DEG, beta=0.0, z1=z1, z2=z2, b=30 * MM, x1=x1, x2=x2, **kw
    )


def agb():
    return G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=70 * MM)


def hand_eps_alpha_spur(z1, z2, m, al, x1=0.0, x2=0.0):
    r1, r2 = z1 * m / 2, z2 * m / 2
    rb1, rb2 = r1 * math.cos(al), r2 * math.cos(al)
    ra1, ra2 = r1 + m * (1 + x1), r2 + m * (1 + x2)
    a = r1 + r2
    g = math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - a * math.sin(al)
    return g / (math.pi * m * math.cos(al))


def test_single_and_mesh_stiffness_spur_by_hand():
    # spur 20/40, x = 0, 20°, standard rack h_fP = 1.25 m_n, solid steel gears:
    # 1/q' = C1 + C2/20 + C3/40 = 0.04723 + 0.0077755 + 0.00644775 = 0.06145325 mm·µm/N
    q = 0.04723 + 0.15551 / 20 + 0.25791 / 40
    assert abs(q - 0.06145325) < 1e-12
    c_th = 1 / q  # 16.2725 N/(mm·µm)
    C_B = (1 + 0.5 * (1.2 - 1.25)) * (1 - 0.02 * (20 - 20))  # 0.975
    c_prime = c_th * 0.8 * 1.0 * C_B * math.cos(0.0)  # 12.6926 N/(mm·µm)
    eps = hand_eps_alpha_spur(20, 40, 3 * MM, 20 * DEG)
    c_ga = c_prime * (0.75 * eps + 0.25)
    k = I.mesh_stiffness_iso(spur())
    np.testing.assert_allclose(float(k.c_th) / N_PER_MM_UM, c_th, rtol=1e-12)
    np.testing.assert_allclose(float(k.c_prime) / N_PER_MM_UM, c_prime, rtol=1e-12)
    np.testing.assert_allclose(float(k.c_prime) / N_PER_MM_UM, 12.6926, atol=5e-5)
    np.testing.assert_allclose(float(k.c_gamma_alpha) / N_PER_MM_UM, c_ga, rtol=1e-12)
    np.testing.assert_allclose(float(k.c_gamma_beta), 0.85 * float(k.c_gamma_alpha), rtol=1e-14)
    np.testing.assert_allclose(float(k.k_mean), c_ga * N_PER_MM_UM * 30 * MM, rtol=1e-12)
    np.testing.assert_allclose(float(k.k_single), c_prime * N_PER_MM_UM * 30 * MM, rtol=1e-12)
    # ISO 6336-1 method C's round figures for standard solid steel gears: c' ≈ 14,
    # c_γ ≈ 20 N/(mm·µm) (method B lands within ~10 % of them for such a pair)
    assert abs(float(k.c_prime) / N_PER_MM_UM / 14 - 1) < 0.15
    assert abs(float(k.c_gamma_alpha) / N_PER_MM_UM / 20 - 1) < 0.15


def test_single_stiffness_with_profile_shift_and_helix_by_hand():
    # the AGB pair: zn = z/(cos²β_b cos β), C_B for α_n = 25°: 0.975 (1 - 0.02 (20 - 25)) = 1.0725
    be = 15 * DEG
    cbb2 = 1 - (math.sin(be) * math.cos(25 * DEG)) ** 2  # cos²β_b
    zn1, zn2 = 23 / (cbb2 * math.cos(be)), 57 / (cbb2 * math.cos(be))
    x1, x2 = 0.25, -0.1
    g = G.gear_pair(
        m_n=4.25 * MM, alpha_n=25 * DEG, beta=be, z1=23, z2=57, b=70 * MM, x1=x1, x2=x2
    )
    q = (
        C[0] + C[1] / zn1 + C[2] / zn2 + C[3] * x1 + C[4] * x1 / zn1 + C[5] * x2
        + C[6] * x2 / zn2 + C[7] * x1**2 + C[8] * x2**2
    )
    C_B = 0.975 * 1.1
    c_prime = 1 / q * 0.8 * C_B * math.cos(be)
    k = I.mesh_stiffness_iso(g)
    np.testing.assert_allclose(float(I.basic_rack_factor(g)), 1.0725, rtol=1e-12)
    np.testing.assert_allclose(float(k.c_prime) / N_PER_MM_UM, c_prime, rtol=1e-12)
    eps = float(G.transverse_contact_ratio(g))
    np.testing.assert_allclose(float(k.c_gamma_alpha), float(k.c_prime) * (0.75 * eps + 0.25), rtol=1e-13)


# ISO/TR 6336-30:2017 Annex A, example 1 (single helical case-carburized pair): m_n 8 mm,
# α_n 20°, β 15.8°, z 17/103, b 100 mm, x 0.145/0, a_w 500 mm, basic rack with
# h_fP = 1.4 m_n (C_B = 0.9), the example's tip diameters d_a 159.66 / 872.35 mm; published
# results: z_n 18.905 / 114.543, c'_th 17.85584, c' 12.37047, c_γα 17.46485,
# c_γβ 14.84512 N/(mm·µm).
TR30 = {"z_n": (18.905, 114.543), "c_th": 17.85584, "c_prime": 12.37047, "c_ga": 17.46485, "c_gb": 14.84512}


def tr30_example1(**kw):
    return G.gear_pair(
        m_n=8 * MM, alpha_n=20 * DEG, beta=15.8 * DEG, z1=17, z2=103, b=100 * MM, x1=0.145,
        x2=0.0, hf=1.4, rho_f=0.39, a_w=500 * MM, **kw
    )


def test_iso_tr_6336_30_example_1_stiffness():
    g = tr30_example1(d_a1=159.66 * MM, d_a2=872.35 * MM)
    zn1, zn2 = (float(v) for v in I.virtual_numbers_of_teeth(g))
    np.testing.assert_allclose((zn1, zn2), TR30["z_n"], rtol=1e-5)
    k = I.mesh_stiffness_iso(g)
    for name, got in (("c_th", k.c_th), ("c_prime", k.c_prime), ("c_ga", k.c_gamma_alpha),
                      ("c_gb", k.c_gamma_beta)):
        np.testing.assert_allclose(float(got) / N_PER_MM_UM, TR30[name], rtol=1e-5, err_msg=name)
    # the approximate z/cos³β would be 0.16 % off in c' — far outside the published digits
    c3 = math.cos(15.8 * DEG) ** 3
    q = C[0] + C[1] * c3 / 17 + C[2] * c3 / 103 + C[3] * 0.145 + C[4] * 0.145 * c3 / 17 + C[7] * 0.145**2
    assert abs(1 / q / TR30["c_th"] - 1) > 1e-3
    # the published tips are the basic-rack tips d + 2 m_n(1 + x) = 159.658 / 872.349 mm
    # rounded to 0.01 mm; that rounding alone moves c_γα by 1.3e-4, so the 1e-5 agreement
    # above needs the given diameters
    k_rack = I.mesh_stiffness_iso(tr30_example1())
    err_rack = abs(float(k_rack.c_gamma_alpha) / N_PER_MM_UM / TR30["c_ga"] - 1)
    assert 5e-5 < err_rack < 3e-4


def test_stiffness_scales_with_modulus_and_blank_factor():
    g = spur()
    k_st = I.mesh_stiffness_iso(g)
    k_al = I.mesh_stiffness_iso(g, E=70e9)
    np.testing.assert_allclose(float(k_al.c_prime) / float(k_st.c_prime), 70 / 206, rtol=1e-13)
    # C_R = 1 + ln(b_s/b)/(5 exp(s_R/(5 m_n))): b_s/b = 0.5, s_R = 3 m_n
    C_R = float(I.gear_blank_factor(0.5, 3.0))
    np.testing.assert_allclose(C_R, 1 + math.log(0.5) / (5 * math.exp(0.6)), rtol=1e-13)
    assert float(I.gear_blank_factor(1.0, 2.0)) == 1.0
    k_web = I.mesh_stiffness_iso(g, C_R=C_R)
    np.testing.assert_allclose(float(k_web.c_prime) / float(k_st.c_prime), C_R, rtol=1e-13)


def test_zone_factor_spur_20deg():
    # known value: Z_H = 2.495 for spur, α_n = 20°, x1 + x2 = 0
    np.testing.assert_allclose(float(I.zone_factor(spur())), 2.495, atol=5e-4)
    # by hand: sqrt(2 / (cos α sin α))
    np.testing.assert_allclose(
        float(I.zone_factor(spur())), math.sqrt(2 / (math.cos(20 * DEG) * math.sin(20 * DEG))), rtol=1e-13
    )


def test_zone_factor_helical_and_shifted_by_hand():
    g = agb()
    al_t = math.atan(math.tan(25 * DEG) / math.cos(15 * DEG))
    be_b = math.asin(math.sin(15 * DEG) * math.cos(25 * DEG))
    want = math.sqrt(2 * math.cos(be_b) / (math.cos(al_t) * math.sin(al_t)))  # α_wt = α_t
    np.testing.assert_allclose(float(I.zone_factor(g)), want, rtol=1e-13)
    # shifted pair at its working centre distance: α_wt from the involute function by hand
    gs = spur(x1=0.4, x2=0.2)
    inv = lambda t: math.tan(t) - t
    target = inv(20 * DEG) + 2 * math.tan(20 * DEG) * 0.6 / 60
    lo, hi = 20 * DEG, 40 * DEG
    for _ in range(200):  # bisection (independent of the code's Newton)
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inv(mid) < target else (lo, mid)
    al_wt = 0.5 * (lo + hi)
    want = math.sqrt(2 * math.cos(al_wt) / (math.cos(20 * DEG) ** 2 * math.sin(al_wt)))
    np.testing.assert_allclose(float(I.zone_factor(gs)), want, rtol=1e-12)
    np.testing.assert_allclose(float(gs.alpha_wt), al_wt, rtol=1e-12)


def test_elasticity_factor_steel():
    # Z_E = 189.8 √(N/mm²) for steel/steel (E = 206 GPa, ν = 0.3); in SI √Pa = 1e3 √(N/mm²)
    np.testing.assert_allclose(float(I.elasticity_factor()) / 1e3, 189.8, atol=0.05)
    want = math.sqrt(1 / (math.pi * 2 * (1 - 0.3**2) / 206e9))
    np.testing.assert_allclose(float(I.elasticity_factor(206e9, 0.3, 206e9, 0.3)), want, rtol=1e-13)


def test_contact_ratio_factor_branches():
    g = spur()
    eps = hand_eps_alpha_spur(20, 40, 3 * MM, 20 * DEG)
    np.testing.assert_allclose(float(I.contact_ratio_factor(g)), math.sqrt((4 - eps) / 3), rtol=1e-13)
    ga = agb()  # eps_beta = 1.357 >= 1
    np.testing.assert_allclose(float(I.contact_ratio_factor(ga)), 1 / math.sqrt(float(ga.eps_alpha)), rtol=1e-13)
    # eps_beta < 1: b = 30 mm
    gh = G.gear_pair(m_n=4.25 * MM, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=30 * MM)
    ea, eb = float(gh.eps_alpha), float(gh.eps_beta)
    assert eb < 1
    np.testing.assert_allclose(
        float(I.contact_ratio_factor(gh)), math.sqrt((4 - ea) / 3 * (1 - eb) + eb / ea), rtol=1e-13
    )


def test_sigma_H0_by_hand_and_tangential_load():
    g = agb()
    T1 = 300e3 / (1500 * 2 * math.pi / 60)  # 300 kW at 1500 r/min, N·m
    F_t = float(I.tangential_load(g, T1))
    np.testing.assert_allclose(F_t, T1 / float(g.r1), rtol=1e-14)
    ea = float(g.eps_alpha)
    Z = (
        float(I.zone_factor(g))
        * math.sqrt(1 / (math.pi * 2 * (1 - 0.3**2) / 206e9))
        * math.sqrt(1 / ea)
        / math.sqrt(math.cos(15 * DEG))
    )
    d1, b, u = 2 * float(g.r1), 70 * MM, 57 / 23
    want = Z * math.sqrt(F_t * (u + 1) / (d1 * b * u))
    np.testing.assert_allclose(float(I.sigma_H0(g, F_t)), want, rtol=1e-12)
    # the DIN 3990 helix factor override: ratio cos β
    s_din = float(I.sigma_H0(g, F_t, Z_beta=I.helix_angle_factor_din3990(g)))
    np.testing.assert_allclose(s_din / want, math.cos(15 * DEG), rtol=1e-12)
    assert 500e6 < want < 2000e6  # a plausible aerospace pitting stress level


def test_grad_sigma_H0_wrt_load():
    g = agb()
    F = 17e3
    d = jax.grad(lambda f: I.sigma_H0(g, f))(F)
    np.testing.assert_allclose(float(d), float(I.sigma_H0(g, F)) / (2 * F), rtol=1e-12)


@pytest.mark.parametrize(
    "args,msg",
    [((0.1, 2.0), r"b_s_over_b=0\.1: web thickness"), ((1.5, 2.0), r"b_s_over_b=1\.5"),
     ((0.5, 0.5), r"s_R_over_m_n=0\.5: rim thickness")],
)
def test_gear_blank_factor_rejects_out_of_range(args, msg):
    with pytest.raises(ValueError, match=msg):
        I.gear_blank_factor(*args)
