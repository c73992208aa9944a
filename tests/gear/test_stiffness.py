"""Tests of the time-varying mesh stiffness (jaxgear/gear/stiffness.py), docs/gear-mesh.md#time-varying-mesh-stiffness."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference
from scipy.integrate import quad

from jaxgear.gear.geometry import contact_points, gear_pair, transverse_contact_ratio
from jaxgear.gear.iso6336 import mesh_stiffness_iso
from jaxgear.gear.stiffness import (
    _half_angle_base,
    build_mesh_stiffness,
    hertz_compliance,
    stiffness_fourier,
    tooth_compliance,
)

DEG = math.pi / 180.0
STEEL = {"E1": 206e9, "nu1": 0.3, "E2": 206e9, "nu2": 0.3}


def rig_geom():
    # centrifuge rig spur pair (docs/reference-cases.md#b-centrifuge-test-rig): m 2 mm, 20°, z 17/42, b 10 mm
    return gear_pair(m_n=2e-3, alpha_n=20 * DEG, beta=0.0, z1=17, z2=42, b=10e-3)


def agb_geom():
    # accessory-gearbox helical pair (docs/gear-mesh.md#pair-geometry, docs/reference-cases.md#a-accessory-gearbox-stage)
    return gear_pair(m_n=4.25e-3, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=70e-3)


@pytest.fixture(scope="module")
def rig():
    return build_mesh_stiffness(rig_geom(), **STEEL)


@pytest.fixture(scope="module")
def agb():
    return build_mesh_stiffness(agb_geom(), **STEEL)


def k_of_phase(stiff):
    return jax.jit(jax.vmap(stiff, in_axes=(0, None)))


# --------------------------------------------------------------------------------------------


def test_period_is_the_mesh_period(rig, agb):
    phases = jnp.linspace(-0.7, 1.3, 37)
    for stiff in (rig, agb):
        f = k_of_phase(stiff)
        k0 = np.asarray(f(phases, 0.0))
        for shift in (1.0, 2.0, -1.0):
            np.testing.assert_allclose(f(phases + shift, 0.0), k0, rtol=1e-11)
        # not periodic for a non-integer shift
        for shift in (0.25, 0.5):
            dev = np.max(np.abs(np.asarray(f(phases + shift, 0.0)) - k0)) / np.mean(k0)
            assert dev > 0.02, f"k(phase + {shift}) == k(phase) (max rel. dev {dev:.3g})"
        # and still 1-periodic away from the nominal centre distance
        np.testing.assert_allclose(f(phases + 1.0, 40e-6), f(phases, 40e-6), rtol=1e-11)


@pytest.mark.parametrize("da", [0.0, 50e-6])
def test_double_contact_fraction_is_eps_alpha_minus_one(da):
    # Spur rig pair with a tiny gate width: the stiffness jumps up when a pair enters at A
    # and down when one leaves at E; the double-contact share of the period between the
    # two jumps must be eps_alpha - 1 (at the operating centre distance a_w + da).
    geom = rig_geom()
    n = 4000
    stiff = build_mesh_stiffness(geom, **STEEL, smoothing=1e-5 * float(geom.p_bt))
    phases = (jnp.arange(n, dtype=float) + 0.5) / n
    k = np.asarray(k_of_phase(stiff)(phases, da))
    dk = np.diff(np.concatenate([k, k[:1]]))
    i_up, i_down = int(np.argmax(dk)), int(np.argmin(dk))
    double = ((i_down - i_up) % n) / n
    eps = float(transverse_contact_ratio(geom, geom.a_w + da))
    tol = 2.0 / n  # one sample at each jump
    assert abs(double - (eps - 1.0)) < tol, (double, eps - 1.0)
    assert abs((1.0 - double) - (2.0 - eps)) < tol
    # the two levels really are single and double contact
    assert np.min(k) > 0.0 and np.max(k) / np.min(k) > 1.4


@pytest.mark.parametrize("pair", ["rig", "agb"])
def test_mean_within_30_percent_of_iso_c_gamma(pair, request):
    stiff = request.getfixturevalue(pair)
    geom = stiff.geom
    k_mean = float(stiff.mean(0.0))
    iso = mesh_stiffness_iso(geom, E=206e9)
    k_iso = float(iso.k_mean)  # c_gamma_alpha * b
    ratio = k_mean / k_iso
    msg = (
        f"{pair}: mean k_m = {k_mean:.4e} N/m, ISO 6336-1 c_gamma*b = {k_iso:.4e} N/m, "
        f"ratio {ratio:.3f}"
    )
    assert 0.7 <= ratio <= 1.3, msg


def test_mean_increases_as_centre_distance_decreases(rig, agb):
    for stiff in (rig, agb):
        m = [float(stiff.mean(da)) for da in (-50e-6, 0.0, 50e-6)]
        assert m[0] > m[1] > m[2], m


def test_gradients_match_central_differences():
    # smoothing 0.05 p_bt makes k smooth on the scale of the FD steps
    # (phase step 1e-5 cycle = 2e-4 gate widths; da step 1e-8 m)
    h_ph, h_da = 1e-5, 1e-8
    ph = jnp.array([0.03, 0.31, 0.52, 0.77] * 2)  # incl. phases inside the entry/exit ramps
    da = jnp.array([0.0] * 4 + [-30e-6] * 4)
    for geom in (rig_geom(), agb_geom()):
        stiff = build_mesh_stiffness(geom, **STEEL, smoothing=0.05 * float(geom.p_bt))
        f = jax.jit(jax.vmap(lambda p, a, stiff=stiff: stiff(p, a)))
        dk = jax.jit(jax.vmap(jax.grad(lambda p, a, stiff=stiff: stiff(p, a), argnums=(0, 1))))
        g_ph, g_da = dk(ph, da)
        fd_ph = (f(ph + h_ph, da) - f(ph - h_ph, da)) / (2 * h_ph)
        fd_da = (f(ph, da + h_da) - f(ph, da - h_da)) / (2 * h_da)
        scale = np.asarray(f(ph, da))
        np.testing.assert_allclose(g_ph, fd_ph, rtol=1e-5, atol=1e-6 * scale.max())
        np.testing.assert_allclose(g_da, fd_da, rtol=1e-5)


def test_differentiable_in_E_and_homogeneous(rig):
    # k is homogeneous of degree 1 in (E1, E2) at fixed nu: E1 dk/dE1 + E2 dk/dE2 = k (Euler)
    @jax.jit
    def k_of(E1, E2, phase):
        stiff = eqx.tree_at(lambda s: (s.E1, s.E2), rig, (E1, E2))
        return stiff(phase, 0.0)

    dk = jax.jit(jax.grad(k_of, argnums=(0, 1)))
    E = jnp.asarray(206e9)
    for phase in (0.1, 0.45):
        g1, g2 = dk(E, E, phase)
        k = k_of(E, E, phase)
        np.testing.assert_allclose(float(E * g1 + E * g2), float(k), rtol=1e-10)
        fd = central_difference(
            lambda e, phase=phase: float(k_of(jnp.asarray(e), E, phase)), 206e9, 1e6
        )
        np.testing.assert_allclose(float(g1), fd, rtol=1e-6)


def test_smoothing_converges_to_the_exact_piecewise_stiffness():
    # Exact stiffness: hard indicator of [s_A, s_E] times the ungated pair stiffness.
    # L1 error over a period: each switching instant contributes jump * 2 w ln 2 (logistic),
    # so the error is linear in w with a known constant; the max error away from the
    # switching instants (> 0.05 p_bt from them) decays much faster.
    geom = rig_geom()
    p_bt = float(geom.p_bt)
    n = 16384
    phases = (jnp.arange(n, dtype=float) + 0.5) / n
    levels = [0.008, 0.004, 0.002]
    s_A, s_E, _ = (float(v) for v in contact_points(geom))
    # one build and one compilation: the gate width is a leaf (the table and the contact
    # window built for the widest gate cover the narrower ones)
    base = build_mesh_stiffness(geom, **STEEL, smoothing=levels[0] * p_bt)

    @eqx.filter_jit
    def both(stiff):
        def one(p):
            c = stiff.pairs(p, 0.0)
            inside = (c.s >= s_A) & (c.s <= s_E)
            k_pair = stiff.pair_stiffness_per_width(c.s) * c.slice_width
            dist = jnp.min(jnp.minimum(jnp.abs(c.s - s_A), jnp.abs(c.s - s_E)))
            return jnp.sum(c.k), jnp.sum(jnp.where(inside, k_pair, 0.0)), dist

        return jax.vmap(one)(phases)

    jump = float(base.pair_stiffness_per_width(s_A) + base.pair_stiffness_per_width(s_E))
    l1, far, predicted = [], [], []
    for lev in levels:
        stiff = eqx.tree_at(lambda s: s.smoothing, base, jnp.asarray(lev * p_bt))
        k_s, k_e, dist = (np.asarray(v) for v in both(stiff))
        err = np.abs(k_s - k_e)
        l1.append(np.mean(err))
        far.append(np.max(err[dist > 0.05 * p_bt]))
        predicted.append(jump * float(geom.b) * 2.0 * lev * p_bt * math.log(2.0) / p_bt)
    slope = np.polyfit(np.log(levels), np.log(l1), 1)[0]
    assert 0.95 < slope < 1.05, (slope, l1)
    np.testing.assert_allclose(l1, predicted, rtol=0.03)
    assert far[0] > far[1] > far[2], far
    assert far[-1] < 1e-6 * float(np.mean(k_e))


def test_slicing_with_zero_helix_reduces_to_spur(rig):
    sliced = build_mesh_stiffness(rig_geom(), **STEEL, n_slices=7)
    assert rig.n_slices == 1 and sliced.n_slices == 7
    phases = jnp.linspace(0.0, 1.0, 53)
    np.testing.assert_allclose(
        k_of_phase(sliced)(phases, 20e-6), k_of_phase(rig)(phases, 20e-6), rtol=1e-13
    )


def _tian_compliances(alpha1, alpha2, nu):
    """Tian (2004) closed-form integrals for a tooth rooted at the base circle.

    Returns (E b/k_b, E b/k_s, E b/k_a) for the load angle alpha1 and base half angle alpha2.
    """
    ca, sa = math.cos(alpha1), math.sin(alpha1)

    def hh(a):
        return math.sin(a) + (alpha2 - a) * math.cos(a)

    kb = quad(
        lambda a: 3 * (1 + ca * ((alpha2 - a) * math.sin(a) - math.cos(a))) ** 2
        * (alpha2 - a) * math.cos(a) / (2 * hh(a) ** 3),
        -alpha1, alpha2, epsabs=0, epsrel=1e-12,
    )[0]
    ks = quad(
        lambda a: 1.2 * (1 + nu) * (alpha2 - a) * math.cos(a) * ca**2 / hh(a),
        -alpha1, alpha2, epsabs=0, epsrel=1e-12,
    )[0]
    ka = quad(
        lambda a: (alpha2 - a) * math.cos(a) * sa**2 / (2 * hh(a)),
        -alpha1, alpha2, epsabs=0, epsrel=1e-12,
    )[0]
    return kb, ks, ka


def test_tooth_integrals_match_tian_closed_form():
    # An independent implementation of the potential-energy integrals (Tian 2004, in the
    # involute angle parametrisation, as reproduced by e.g. Liang, Zuo & Pandey 2014) for a
    # tooth whose root is the base circle: our Cartesian beam integrals must agree.
    geom = rig_geom()
    r_b = float(geom.rb1)
    alpha2 = _half_angle_base(17, 0.0, 20 * DEG, float(geom.alpha_t))
    nu = 0.3
    rho = np.linspace(0.25, 0.95, 5) * math.sqrt(float(geom.ra1) ** 2 - r_b**2)
    tc = tooth_compliance(rho, r_b=r_b, r_f=r_b, psi_b=alpha2, r_int=0.5 * r_b)
    for i, r in enumerate(rho):
        alpha1 = r / r_b - alpha2
        kb, ks, ka = _tian_compliances(alpha1, alpha2, nu)
        np.testing.assert_allclose(tc.bending[i], kb, rtol=1e-9)
        np.testing.assert_allclose(tc.shear[i] * 2 * (1 + nu), ks, rtol=1e-9)  # G = E/2(1+nu)
        np.testing.assert_allclose(tc.axial[i], ka, rtol=1e-9)


def test_single_pair_stiffness_against_literature(rig):
    geom = rig.geom
    b = float(geom.b)
    # Yang & Lin (1987) Hertzian stiffness k_h = pi E b / (4 (1 - nu^2)), steel, b = 10 mm
    k_h = math.pi * 206e9 * b / (4 * (1 - 0.3**2))
    np.testing.assert_allclose(b / float(hertz_compliance(206e9, 0.3, 206e9, 0.3)), k_h, rtol=1e-14)
    # ISO 6336-1 method B single stiffness c' (maximum stiffness of one tooth pair per unit
    # face width; c'_th from the q' polynomial, C_M = 0.8, C_B): the potential-energy
    # single-pair stiffness over the single-contact zone must lie within +-30 %.
    from jaxgear.gear.geometry import contact_points

    s_A, s_E, _ = (float(v) for v in contact_points(geom))
    p_bt = float(geom.p_bt)
    s = jnp.linspace(s_E - p_bt, s_A + p_bt, 21)  # single-contact zone
    k_single = float(jnp.max(eqx.filter_jit(lambda st: st.pair_stiffness_per_width(s))(rig)))
    c_iso = float(mesh_stiffness_iso(geom, E=206e9).c_prime)
    assert 0.7 < k_single / c_iso < 1.3, (
        f"single-pair stiffness {k_single / 1e9:.3f} N/(mm um), ISO c' {c_iso / 1e9:.3f}"
    )
    # and the component ratios at the pitch point follow the published pattern
    # (Tian 2004; Chaari et al. 2009): axial compression is by far the stiffest part.
    r_b = float(geom.rb1)
    alpha2 = _half_angle_base(17, 0.0, 20 * DEG, float(geom.alpha_t))
    s_C = r_b * math.tan(float(geom.alpha_wt))
    tc = tooth_compliance(
        np.array([s_C]), r_b=r_b, r_f=float(geom.rf1), psi_b=alpha2, r_int=0.5 * float(geom.rf1)
    )
    assert tc.axial[0] < 0.1 * min(tc.bending[0], tc.fillet[0], 2.6 * tc.shear[0])


def test_fourier_amplitudes(rig):
    mean, amps = stiffness_fourier(rig, 0.0, 3, n_phase=256)
    np.testing.assert_allclose(float(mean), float(rig.mean(0.0, n_phase=256)), rtol=1e-13)
    # direct quadrature with another sample count must give the same amplitudes
    n = 1000
    ph = (jnp.arange(n, dtype=float) + 0.5) / n
    k = np.asarray(k_of_phase(rig)(ph, 0.0))
    for h in range(1, 4):
        c = np.mean(k * np.exp(-2j * np.pi * h * np.asarray(ph)))
        np.testing.assert_allclose(float(amps[h - 1]), 2 * abs(c), rtol=1e-6)
    assert amps.shape == (3,) and float(amps[0]) > float(amps[1]) > float(amps[2]) > 0.0


def test_pairs_sum_to_k_and_kinematics(agb):
    c, k = eqx.filter_jit(lambda st: (st.pairs(0.0, 0.0), st(0.0, 0.0)))(agb)
    assert c.k.shape == (agb.n_pairs, agb.n_slices)
    np.testing.assert_allclose(float(jnp.sum(c.k)), float(k), rtol=1e-14)
    geom = agb.geom
    _, _, L = contact_points(geom)
    np.testing.assert_allclose(np.asarray(c.rho1 + c.rho2), float(L), rtol=1e-14)
    # phase 0: a pair at the pitch point in the mid-face slice (even slice count -> the two
    # middle slices straddle it symmetrically)
    s_C = float(geom.rb1) * math.tan(float(geom.alpha_wt))
    pos = np.asarray(c.s)
    p_bt = float(geom.p_bt)
    offset = np.min(np.abs(((pos - s_C) / p_bt + 0.5) % 1.0 - 0.5), axis=0) * p_bt
    dz = float(jnp.tan(jnp.abs(geom.beta_b)) * geom.b) * np.abs(np.asarray(agb.slice_pos))
    np.testing.assert_allclose(offset, np.minimum(dz % p_bt, p_bt - dz % p_bt), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"E1": -1.0}, "E1=-1.0"),
        ({"E2": 0.0}, "E2=0.0"),
        ({"nu1": 0.5}, "nu1=0.5"),
        ({"nu2": -0.1}, "nu2=-0.1"),
        ({"n_slices": 0}, "n_slices=0"),
        ({"n_profile": 8}, "n_profile=8"),
        ({"smoothing": 0.0}, "smoothing=0.0"),
        ({"smoothing": 1.0}, "smoothing=1.0"),
        ({"r_int1": 0.02}, "r_int1=0.02"),
        ({"r_int2": -1e-3}, "r_int2=-0.001"),
    ],
)
def test_bad_input_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_mesh_stiffness(rig_geom(), **{**STEEL, **kwargs})


def test_fourier_bad_input_raises(rig):
    with pytest.raises(ValueError, match="n_harmonics=0"):
        stiffness_fourier(rig, 0.0, 0)
    with pytest.raises(ValueError, match="n_phase=4"):
        stiffness_fourier(rig, 0.0, 3, n_phase=4)


@pytest.mark.parametrize("pair", ["rig", "agb"])
def test_fitted_runtime_stiffness_reproduces_the_exact_model(pair):
    # The solver's run-time form (Fourier in phase × Chebyshev in Δa) against the exact
    # sliced potential-energy model: values, period, mean and phase derivative.
    from jaxgear.gear.stiffness import fit_error, fit_fourier_stiffness

    geom = {"rig": rig_geom, "agb": agb_geom}[pair]()
    # with the built-in cases' entry/exit smoothing (5 % of p_bt); sharper gates need more
    # Chebyshev terms in Δa (the build checks the fit error, see jaxgear._build)
    exact = build_mesh_stiffness(geom, **STEEL, smoothing=0.05 * float(geom.p_bt),
                                 n_slices=None if pair == "agb" else 1)
    da_max = 0.06 * float(exact.geom.m_n)
    fit = fit_fourier_stiffness(exact, da_max=da_max)
    assert fit_error(fit) < 2e-4  # max error / mean stiffness over random (phase, Δa)
    assert fit.a.shape[1] < 128  # harmonics truncated to what the smoothness needs
    np.testing.assert_allclose(float(fit(0.3, 1e-5)), float(fit(1.3, 1e-5)), rtol=1e-12)
    np.testing.assert_allclose(float(fit.mean(2e-5)), float(exact.mean(2e-5)), rtol=1e-5)
    dk_fit = float(jax.grad(fit)(0.37, 1e-5))
    dk_ex = float(jax.grad(exact)(0.37, 1e-5))
    scale = float(exact.mean(0.0))
    assert abs(dk_fit - dk_ex) < 5e-3 * scale
