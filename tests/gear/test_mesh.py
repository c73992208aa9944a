"""Gear mesh element (docs/gear-mesh.md): projection vector, dead zone, TE, backlash, force.

Reference pair: docs/gear-mesh.md#pair-geometry (m_n 4.25 mm, α_n 25°, z 23/57, β 15°, b 70 mm, x = 0);
spur pair: docs/reference-cases.md#b-centrifuge-test-rig (m 2 mm, α 20°, z 17/42, b 10 mm).
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference, rel_err, tree_allclose

from jaxgear.gear.geometry import backlash_change, backlash_change_linear, gear_pair
from jaxgear.gear.mesh import (
    AbstractMeshStiffness,
    Backlash,
    GearMesh,
    HarmonicError,
    HarmonicMeshStiffness,
    dead_zone,
    equivalent_mass,
    flank_normal,
    gear_mesh,
    line_of_action,
    mesh_damping,
    projection_vector,
    smooth_contact_gate,
    smooth_dead_zone,
)

DEG = math.pi / 180.0
RPM = 2.0 * math.pi / 60.0
K_MEAN = 1.2e9  # N/m, order of ISO 6336 c_gamma * b for the reference pair
B0 = 40e-6  # half gap, m


@pytest.fixture(scope="module")
def helical():
    return gear_pair(m_n=4.25e-3, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=0.070)


@pytest.fixture(scope="module")
def spur():
    return gear_pair(m_n=2e-3, alpha_n=20 * DEG, beta=0.0, z1=17, z2=42, b=0.010)


def _stiffness():
    return HarmonicMeshStiffness(K_MEAN, [1.5e8, 0.4e8], [0.3, -1.1])


def _error():
    return HarmonicError(
        amplitudes=[2e-6, 0.7e-6, 0.3e-6],
        phases=[0.2, -0.5, 1.3],
        runout1=1.5e-6,
        runout1_phase=0.4,
        runout2=2.5e-6,
        runout2_phase=-0.9,
    )


def _mesh(geom, *, gamma=0.3, flank=1, c_m=3.0e3):
    backlash = Backlash(B0, runout1=1e-6, runout1_phase=0.7, runout2=2e-6, runout2_phase=-0.2)
    return gear_mesh(
        geom,
        _stiffness(),
        omega1=1500 * RPM,
        gamma=gamma,
        flank=flank,
        error=_error(),
        backlash=backlash,
        c_m=c_m,
    )


# jitted once per mesh structure (arrays are traced, so new values do not recompile)
_force_jit = eqx.filter_jit(lambda m, t, q, qd: m.force(t, q, qd))
_deflection_jit = eqx.filter_jit(lambda m, q, da: m.deflection(q, da))
_projection_jit = eqx.filter_jit(lambda m, da: m.projection(da))


def _a(x):
    return jnp.asarray(x, dtype=float)


def _force(mesh, t, q, qdot):
    return _force_jit(mesh, _a(t), _a(q), _a(qdot))


def _deflection(mesh, q, da):
    return _deflection_jit(mesh, _a(q), _a(da))


def _projection(mesh, da):
    return _projection_jit(mesh, _a(da))


def _without_te(mesh, *, backlash=True):
    """The same mesh (same pytree structure, so no recompilation) with e(t) = 0 (and b = 0)."""
    zero = lambda x: jnp.zeros_like(x)
    mesh = eqx.tree_at(
        lambda m: (m.error.amplitudes, m.error.runout1, m.error.runout2),
        mesh,
        replace_fn=zero,
    )
    if not backlash:
        mesh = eqx.tree_at(
            lambda m: (m.backlash.b0, m.backlash.runout1, m.backlash.runout2), mesh, replace_fn=zero
        )
    return mesh


def _near_kink(mesh, t, q, offset):
    """Turn the pinion (θz1) so that the dead-zone argument x = δ + Δa n·e_c − e equals
    b + offset at time t (V, b and Δa do not depend on θz1)."""
    q = np.array(q, dtype=float)
    out = _force(mesh, t, q, np.zeros(12))
    V = _projection(mesh, out.da)
    x = float(mesh.gap_coordinate(out.delta, out.da, V)) - float(out.e)
    q[5] += (float(out.b) + offset - x) / float(V[5])
    return q


def _frame(gamma):
    e_c = np.array([np.cos(gamma), np.sin(gamma), 0.0])
    e_t = np.array([-np.sin(gamma), np.cos(gamma), 0.0])
    return e_c, e_t


# --------------------------------------------------------------------------------------------
# projection vector
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("flank", [1, -1])
@pytest.mark.parametrize("gamma", [0.0, 0.7, -2.4])
def test_spur_reduces_to_textbook_form(spur, gamma, flank):
    # Textbook lumped spur mesh (e.g. Kahraman & Singh; Özgüven & Houser 1988), both gear
    # rotations about +z: δ = (x1−x2) sin ψ + (y1−y2) cos ψ + r_b1 θz1 + r_b2 θz2 with ψ the
    # angle of the LoA from +y: ψ = α_wt − γ (flank +1). For the reverse flank the LoA is the
    # other tangent, n_t = (sin(α+γ), −cos(α+γ)) and the torsional terms change sign.
    alpha = float(spur.alpha_wt)
    rb1, rb2 = float(spur.rb1), float(spur.rb2)
    V = np.asarray(line_of_action(spur.alpha_wt, spur.beta_b, gamma, spur.rb1, spur.rb2, flank))
    if flank == 1:
        sx, sy = np.sin(alpha - gamma), np.cos(alpha - gamma)
    else:
        sx, sy = np.sin(alpha + gamma), -np.cos(alpha + gamma)
    expected = np.array([sx, sy, 0, 0, 0, flank * rb1, -sx, -sy, 0, 0, 0, flank * rb2])
    np.testing.assert_allclose(V, expected, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("flank", [1, -1])
def test_helical_translational_and_torsional_parts(helical, flank):
    # Helical lumped model (Kahraman 1994 type): translations and torsion along the LoA scaled
    # by cos β_b, the axial DOF by sin β_b, equal and opposite on the two gears.
    gamma = 0.4
    alpha, beta_b = float(helical.alpha_wt), float(helical.beta_b)
    np.testing.assert_allclose(alpha, 25.769 * DEG, atol=1e-3 * DEG)  # docs/gear-mesh.md#pair-geometry
    np.testing.assert_allclose(beta_b, 13.566 * DEG, atol=1e-3 * DEG)
    V = np.asarray(
        line_of_action(helical.alpha_wt, helical.beta_b, gamma, helical.rb1, helical.rb2, flank)
    )
    e_c, e_t = _frame(gamma)
    n_t = np.sin(alpha) * e_c + flank * np.cos(alpha) * e_t
    cb, sb = np.cos(beta_b), np.sin(beta_b)
    rb1, rb2 = float(helical.rb1), float(helical.rb2)
    np.testing.assert_allclose(V[0:2], cb * n_t[:2], rtol=1e-13)
    np.testing.assert_allclose(V[2], -flank * sb, rtol=1e-13)
    np.testing.assert_allclose(V[6:9], -V[0:3], rtol=1e-13)
    np.testing.assert_allclose(V[5], flank * rb1 * cb, rtol=1e-13)
    np.testing.assert_allclose(V[11], flank * rb2 * cb, rtol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(V[0:3]), 1.0, rtol=1e-14)
    # tilting terms at the pitch point: ρ1 × n with ρ1 = r_w1 e_c (x, y parts r_w1 n_z (sin γ, −cos γ))
    rw1, rw2 = rb1 / np.cos(alpha), rb2 / np.cos(alpha)
    np.testing.assert_allclose(V[3:5], rw1 * V[2] * np.array([np.sin(gamma), -np.cos(gamma)]))
    np.testing.assert_allclose(V[9:11], rw2 * V[2] * np.array([np.sin(gamma), -np.cos(gamma)]))
    np.testing.assert_allclose(rw1 + rw2, float(helical.a_w), rtol=1e-13)


def test_matches_reference_study_printed_V(helical):
    # docs/gear-mesh.md#flank-normal-and-projection-vector prints V with the contact at the base-circle tangency points T1, T2, its
    # θz2 counted in the opposite sense, its "+sin β" axial entry (a left-hand pinion in our
    # convention: β_b < 0), and α − γ to be read in the wheel row too.
    alpha, beta, rb1, rb2 = (
        float(v) for v in (helical.alpha_wt, helical.beta_b, helical.rb1, helical.rb2)
    )
    gamma = 0.35
    psi = alpha - gamma
    printed = np.array(
        [
            np.sin(psi) * np.cos(beta), np.cos(psi) * np.cos(beta), np.sin(beta),
            -rb1 * np.sin(psi) * np.sin(beta), -rb1 * np.cos(psi) * np.sin(beta), rb1 * np.cos(beta),
            -np.sin(psi) * np.cos(beta), -np.cos(psi) * np.cos(beta), -np.sin(beta),
            -rb2 * np.sin(psi) * np.sin(beta), -rb2 * np.cos(psi) * np.sin(beta), -rb2 * np.cos(beta),
        ]
    )  # fmt: skip
    printed_our_sense = printed * np.where(np.arange(12) == 11, -1.0, 1.0)
    n = flank_normal(alpha, -beta, gamma, 1)
    t1 = np.array([np.cos(psi), -np.sin(psi), 0.0])  # n_t × z
    V_tangent = np.asarray(projection_vector(n, rb1 * t1, -rb2 * t1))
    np.testing.assert_allclose(V_tangent, printed_our_sense, rtol=1e-13, atol=1e-16)
    # at the pitch point only the tilting entries differ (moving the point along the LoA by λ
    # adds λ n_t × n, which has no z part): translations and torsion are the same
    V_pitch = np.asarray(line_of_action(alpha, -beta, gamma, rb1, rb2, 1))
    same = np.array([0, 1, 2, 5, 6, 7, 8, 11])
    np.testing.assert_allclose(V_pitch[same], printed_our_sense[same], rtol=1e-13)
    assert np.max(np.abs(V_pitch[[3, 4, 9, 10]] - printed_our_sense[[3, 4, 9, 10]])) > 1e-3


def test_rigid_motions_and_meshing_rotation(helical, spur):
    rng = np.random.default_rng(0)
    for geom in (helical, spur):
        mesh = _without_te(_mesh(geom), backlash=False)
        a_w = float(geom.a_w)
        e_c, e_t = _frame(float(mesh.gamma))
        rb1, rb2 = float(geom.rb1), float(geom.rb2)
        for da in (0.0, 2e-5):
            scale = 1e-4
            r2 = (a_w + da) * e_c  # deformed wheel-centre position the element uses
            # rigid translation of both gears, any direction
            u = rng.normal(size=3) * scale
            q = np.concatenate([u, np.zeros(3), u, np.zeros(3)])
            assert abs(float(_deflection(mesh, q, da))) < 1e-15 * scale
            # infinitesimal rigid rotation of the pair about an arbitrary axis through the origin
            th = rng.normal(size=3) * 1e-3
            q = np.concatenate([np.zeros(3), th, np.cross(th, r2), th])
            assert abs(float(_deflection(mesh, q, da))) < 1e-15
            # rotation of the whole gearbox about the pinion axis (wheel carried along)
            phi = 1e-3
            q = np.zeros(12)
            q[[5, 11]] = phi
            q[6:9] = phi * (a_w + da) * e_t
            assert abs(float(_deflection(mesh, q, da))) < 1e-17
            # ... whereas turning both gears by φ about their own axes is not δ-free:
            q[6:9] = 0.0
            cb = np.cos(float(geom.beta_b))
            np.testing.assert_allclose(_deflection(mesh, q, da), cb * (rb1 + rb2) * phi, rtol=1e-12)
            # meshing rotation θz1 = φ, θz2 = −φ r_b1/r_b2 (spur and helical, exact)
            q = np.zeros(12)
            q[5], q[11] = phi, -phi * rb1 / rb2
            assert abs(float(_deflection(mesh, q, da))) < 1e-18
        # and the force of a rigid translation is zero (no TE, no backlash)
        u = rng.normal(size=3) * 1e-4
        q = jnp.asarray(np.concatenate([u, np.zeros(3), u, np.zeros(3)]))
        out = _force(mesh, 0.0, q, q)
        assert abs(float(out.F_n)) < 1e-12 * K_MEAN * 1e-4


def test_linearised_stiffness_psd_rank_one(helical):
    mesh = _mesh(helical)
    for da in (0.0, -3e-5):
        K = np.asarray(mesh.linearised_stiffness(da))
        V = np.asarray(_projection(mesh, da))
        np.testing.assert_array_equal(K, K.T)
        w = np.linalg.eigvalsh(K)
        np.testing.assert_allclose(w[-1], K_MEAN * V @ V, rtol=1e-12)
        assert np.all(np.abs(w[:-1]) < 1e-12 * w[-1])
        assert np.min(w) > -1e-12 * w[-1]
        s = np.linalg.svd(K, compute_uv=False)
        assert np.sum(s > 1e-10 * s[0]) == 1


def test_alpha_wt_and_projection_follow_centre_distance(helical):
    mesh = _mesh(helical)
    a_w = float(helical.a_w)
    c = float(helical.a * jnp.cos(helical.alpha_t))
    # cos α_wt = a cos α_t / (a_w + Δa)  ⇒  dα_wt/dΔa = c / (a_w² sin α_wt)
    alpha_and_slope = jax.jit(jax.vmap(jax.value_and_grad(mesh.operating_pressure_angle)))
    das = jnp.asarray([0.0, 1e-5, -1e-4])
    alpha, dalpha = alpha_and_slope(das)
    np.testing.assert_allclose(alpha, np.arccos(c / (a_w + das)), rtol=1e-13)
    alpha = np.arccos(c / (a_w + das))
    np.testing.assert_allclose(dalpha, c / ((a_w + das) ** 2 * np.sin(alpha)), rtol=1e-12)
    dV = jax.jit(jax.jacfwd(mesh.projection))(1e-5)
    dV_fd = central_difference(lambda d: _projection(mesh, d), 1e-5, 1e-8)
    assert rel_err(dV, dV_fd) < 1e-6


# --------------------------------------------------------------------------------------------
# forces
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("flank", [1, -1])
def test_force_balance_lever_arms_and_virtual_work(helical, flank):
    mesh = _mesh(helical, flank=flank)
    rng = np.random.default_rng(1)
    a_w = float(helical.a_w)
    gamma = float(mesh.gamma)
    e_c, e_t = _frame(gamma)
    # a loaded state: pinion turned in its driving direction by 3 b0 / r_b1, plus noise
    q = rng.normal(size=12) * 1e-6
    q[5] += flank * 3 * B0 / float(helical.rb1)
    qdot = rng.normal(size=12) * 1e-3
    t = 1.3e-3
    out = _force(mesh, t, q, qdot)
    F_n, Q, da = float(out.F_n), np.asarray(out.generalized_force), float(out.da)
    assert F_n > 0.0 and float(out.gate) > 0.999
    F1, M1, F2, M2 = Q[0:3], Q[3:6], Q[6:9], Q[9:12]
    np.testing.assert_allclose(F1, -F2, rtol=1e-14)
    alpha = float(mesh.operating_pressure_angle(da))
    rw1 = float(helical.rb1) / np.cos(alpha)
    rho1, rho2 = rw1 * e_c, (rw1 - a_w - da) * e_c
    np.testing.assert_allclose(M1, np.cross(rho1, F1), rtol=1e-12, atol=1e-12 * F_n * rw1)
    np.testing.assert_allclose(M2, np.cross(rho2, F2), rtol=1e-12, atol=1e-12 * F_n * rw1)
    # zero net wrench about the origin (internal force pair acting at one point)
    net = M1 + M2 + np.cross((a_w + da) * e_c, F2)
    assert np.max(np.abs(net)) < 1e-12 * F_n * rw1
    # virtual work: Q = −F_n ∂δ/∂q at the operating geometry
    J = jax.jit(jax.jacfwd(lambda qq: mesh.deflection(qq, da)))(jnp.asarray(q))
    np.testing.assert_allclose(Q, -F_n * np.asarray(J), rtol=1e-13, atol=1e-13 * F_n)
    # physics of the loaded flank: the wheel is pushed away from the pinion, the reaction
    # torques oppose the pinion's drive and drive the wheel the other way, and the pinion's
    # thrust follows the right-hand rule for a right-hand driver (β > 0)
    assert F2 @ e_c > 0.0
    assert flank * M1[2] < 0.0 and flank * M2[2] < 0.0
    assert flank * F1[2] > 0.0
    # components: docs/gear-mesh.md with the operating normal pressure angle and operating helix angle
    beta_b = float(helical.beta_b)
    alpha_wn = np.arcsin(np.sin(alpha) * np.cos(beta_b))
    beta_w = np.arctan(np.tan(beta_b) / np.cos(alpha))
    np.testing.assert_allclose(out.F_T, F_n * np.cos(alpha_wn) * np.cos(beta_w), rtol=1e-12)
    np.testing.assert_allclose(out.F_r, F_n * np.sin(alpha_wn), rtol=1e-12)
    np.testing.assert_allclose(out.F_a, F_n * np.cos(alpha_wn) * np.sin(beta_w), rtol=1e-12)
    np.testing.assert_allclose(
        F2,
        out.F_r * e_c + flank * out.F_T * e_t - flank * out.F_a * np.array([0, 0, 1.0]),
        rtol=1e-12,
    )
    np.testing.assert_allclose(abs(M1[2]), out.F_T * rw1, rtol=1e-12)  # torque = F_T r_w1
    # and the force law itself
    np.testing.assert_allclose(F_n, out.k_m * out.delta_m + mesh.c_m * out.delta_m_dot, rtol=1e-14)
    np.testing.assert_allclose(out.delta, np.asarray(_projection(mesh, da)) @ q, rtol=1e-14)


def test_static_mesh_force_from_rotation(spur):
    # pinion turned by φ against a fixed wheel, no TE: Δ_m = r_b1 φ − b (deep in contact),
    # F_n = k_m(φ_m) Δ_m, and the reaction torque on the pinion is −F_n r_b1
    mesh = _without_te(_mesh(spur, c_m=0.0))
    rb1 = float(spur.rb1)
    phi = 5 * B0 / rb1
    q = np.zeros(12)
    q[5] = phi
    t = 0.37 / float(mesh.f_m)
    out = _force(mesh, t, q, np.zeros(12))
    b = (
        B0
        + 1e-6 * np.cos(2 * np.pi * float(mesh.f1) * t + 0.7)
        + 2e-6 * np.cos(2 * np.pi * float(mesh.f2) * t - 0.2)
    )
    np.testing.assert_allclose(out.b, b, rtol=1e-12)
    k = K_MEAN + 1.5e8 * np.cos(2 * np.pi * 0.37 + 0.3) + 0.4e8 * np.cos(4 * np.pi * 0.37 - 1.1)
    np.testing.assert_allclose(out.k_m, k, rtol=1e-12)
    np.testing.assert_allclose(out.F_n, k * (rb1 * phi - b), rtol=1e-10)
    np.testing.assert_allclose(out.generalized_force[5], -out.F_n * rb1, rtol=1e-12)


def test_mesh_phase_and_frequencies(helical):
    mesh = _mesh(helical)
    np.testing.assert_allclose(mesh.f_m, 575.0, rtol=1e-14)  # docs/gear-mesh.md#pair-geometry: 23 · 25 Hz
    np.testing.assert_allclose(mesh.f1, 25.0, rtol=1e-14)
    np.testing.assert_allclose(mesh.f2, 25.0 * 23 / 57, rtol=1e-14)
    np.testing.assert_allclose(mesh.mesh_phase(1.0 / 575.0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(
        mesh.mesh_phase(0.2), 23 * 1500 * RPM * 0.2 / (2 * np.pi), rtol=1e-14
    )


# --------------------------------------------------------------------------------------------
# dead zone smoothing
# --------------------------------------------------------------------------------------------


def test_smooth_dead_zone_converges_linearly():
    b = 50e-6
    x = np.concatenate([np.linspace(-3 * b, 3 * b, 6001), [b, -b, 0.0]])
    exact = np.asarray(dead_zone(x, b))
    np.testing.assert_array_equal(exact[[-3, -2, -1]], 0.0)
    np.testing.assert_allclose(exact[0], -2 * b, rtol=1e-15)
    eps_levels = b * np.array([1e-1, 1e-2, 1e-3, 1e-4])
    f = jax.jit(jax.vmap(smooth_dead_zone, in_axes=(None, None, 0)))
    errs = np.max(np.abs(np.asarray(f(x, b, eps_levels)) - exact), axis=1)
    # bound |D_ε − D| < ε ln 2, attained at ±b; slope 1 in log-log
    assert np.all(errs <= eps_levels * np.log(2) * (1 + 1e-9))
    np.testing.assert_allclose(errs / eps_levels, np.log(2), rtol=1e-6)
    slope = np.polyfit(np.log(eps_levels), np.log(errs), 1)[0]
    np.testing.assert_allclose(slope, 1.0, atol=1e-3)
    # zero backlash: exactly the identity, for any eps
    np.testing.assert_allclose(smooth_dead_zone(x, 0.0, 1e-7), x, rtol=1e-14, atol=1e-20)


def test_smooth_dead_zone_derivative_and_gate():
    b, eps = 50e-6, 0.5e-6
    x = jnp.asarray(np.concatenate([np.linspace(-3 * b, 3 * b, 601), [b, -b, 0.0, 1e-3, -1e-3]]))
    grads = jax.jit(jax.vmap(jax.grad(smooth_dead_zone, argnums=(0, 2)), in_axes=(0, None, None)))
    dD, dDe = grads(x, b, eps)
    gate = jax.jit(jax.vmap(smooth_contact_gate, in_axes=(None, None, 0)))
    g = gate(x, b, jnp.asarray([eps]))[0]
    assert np.all(np.isfinite(dD)) and np.all(np.isfinite(dDe))
    assert np.all((dD > 0.0) & (dD <= 1.0 + 1e-15))
    np.testing.assert_allclose(dD, g, rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(g[-5:-3], 0.5, rtol=1e-6)  # half way at the kinks
    # far from ±b the gate approaches the exact contact indicator as ε → 0
    xs = np.asarray(x)
    away = np.abs(np.abs(xs) - b) >= 0.1 * b
    indicator = (np.abs(xs) > b).astype(float)
    g_levels = np.asarray(gate(xs[away], b, jnp.asarray([1e-1 * b, 1e-2 * b, 1e-3 * b])))
    gaps = np.max(np.abs(g_levels - indicator[away]), axis=1)
    assert gaps[0] < 0.5 and gaps[1] < 1e-4 and gaps[2] < 1e-40
    assert gaps[0] > gaps[1] > gaps[2]
    # extreme ratios stay finite (no overflow in softplus/sigmoid)
    big = smooth_dead_zone(jnp.array([1e-2, -1e-2]), b, 1e-15)
    np.testing.assert_allclose(big, [1e-2 - b, -1e-2 + b], rtol=1e-12)


# --------------------------------------------------------------------------------------------
# backlash and transmission error
# --------------------------------------------------------------------------------------------


def test_backlash_centre_distance_dependence(helical):
    mesh = _mesh(helical)
    t = 2.1e-3
    alpha_wt, beta_b = float(helical.alpha_wt), float(helical.beta_b)
    b_at = jax.jit(jax.vmap(mesh.half_gap, in_axes=(None, 0)))
    das = np.array([1e-7, 1e-6, 1e-5, -1e-6, -1e-5, 1e-4])
    db = np.asarray(b_at(t, das) - b_at(t, np.zeros_like(das)))
    # the half gap changes by half the exact total normal backlash change
    exact = np.array([float(backlash_change(helical, d)) for d in das]) / 2
    np.testing.assert_allclose(db, exact, rtol=1e-10)
    # ... ≈ Δa sin α_wt cos β_b for small Δa, with a quadratic remainder
    lin = das * np.sin(alpha_wt) * np.cos(beta_b)
    np.testing.assert_allclose(
        lin, np.asarray(jax.vmap(lambda d: backlash_change_linear(helical, d))(das)) / 2, rtol=1e-13
    )
    rel = np.abs(db - lin) / np.abs(lin)
    assert np.all(rel[np.abs(das) <= 1e-5] < 1e-3)
    assert np.all(db[das > 0] > 0) and np.all(db[das < 0] < 0)
    np.testing.assert_allclose(rel[2] / rel[1], 10.0, rtol=0.05)  # remainder ∝ Δa²


def _common_period_samples(mesh, n_samples):
    # f2 = f1 z1/z2 with z1, z2 coprime: everything repeats after z2 pinion revolutions
    z2 = mesh.geometry.z2
    T = z2 / float(mesh.f1)
    return np.arange(n_samples) * (T / n_samples), T


def test_transmission_error_and_backlash_spectra(helical):
    mesh = _mesh(helical)
    n = 8192
    t, T = _common_period_samples(mesh, n)
    e = np.asarray(jax.jit(jax.vmap(mesh.transmission_error))(t))
    b = np.asarray(jax.jit(jax.vmap(mesh.half_gap, in_axes=(0, None)))(t, 0.0))
    freqs = np.fft.rfftfreq(n, T / n)

    def amp(signal):
        X = np.fft.rfft(signal) / n
        A = 2 * np.abs(X)
        A[0] /= 2
        return A

    def line(f):
        k = round(f * T)
        np.testing.assert_allclose(freqs[k], f, rtol=1e-12)
        return k

    A = amp(e)
    err = _error()
    expected = {line(k * float(mesh.f_m)): float(err.amplitudes[k - 1]) for k in (1, 2, 3)}
    expected[line(float(mesh.f1))] = 1.5e-6
    expected[line(float(mesh.f2))] = 2.5e-6
    for k, a in expected.items():
        np.testing.assert_allclose(A[k], a, rtol=1e-6)
    others = np.delete(A, list(expected))
    assert np.max(others) < 1e-9 * max(expected.values())
    # the half gap: mean b0, lines at f1 and f2 with the runout amplitudes
    Ab = amp(b)
    np.testing.assert_allclose(Ab[0], B0, rtol=1e-10)
    np.testing.assert_allclose(Ab[line(float(mesh.f1))], 1e-6, rtol=1e-6)
    np.testing.assert_allclose(Ab[line(float(mesh.f2))], 2e-6, rtol=1e-6)


# --------------------------------------------------------------------------------------------
# damping
# --------------------------------------------------------------------------------------------


def test_mesh_damping_closed_form_and_modal_damping_ratio(spur):
    I1, I2, zeta = 2.3e-4, 6.1e-3, 0.07
    rb1, rb2 = float(spur.rb1), float(spur.rb2)
    m_e = I1 * I2 / (I1 * rb2**2 + I2 * rb1**2)
    np.testing.assert_allclose(equivalent_mass(I1, I2, rb1, rb2), m_e, rtol=1e-14)
    np.testing.assert_allclose(1 / m_e, rb1**2 / I1 + rb2**2 / I2, rtol=1e-14)
    c_m = mesh_damping(zeta, K_MEAN, I1, I2, rb1, rb2)
    np.testing.assert_allclose(c_m, 2 * zeta * np.sqrt(K_MEAN * m_e), rtol=1e-14)
    mesh = gear_mesh(spur, _stiffness(), omega1=1500 * RPM, zeta=zeta, I1=I1, I2=I2)
    np.testing.assert_allclose(mesh.c_m, c_m, rtol=1e-14)
    # two rigid gears on the linearised mesh (θz DOFs only): the non-rigid mode has
    # ω_n = √(k̄/m_e) and damping ratio ζ
    idx = np.array([5, 11])
    K = np.asarray(mesh.linearised_stiffness())[np.ix_(idx, idx)]
    C = np.asarray(mesh.linearised_damping())[np.ix_(idx, idx)]
    Minv = np.diag([1 / I1, 1 / I2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-6 * np.max(np.abs(lam))]
    assert lam.size == 2
    wn = np.abs(lam[0])
    np.testing.assert_allclose(wn, np.sqrt(K_MEAN / m_e), rtol=1e-10)
    np.testing.assert_allclose(-lam.real / np.abs(lam), zeta, rtol=1e-10)


def test_damping_acts_only_in_contact(helical):
    mesh = _without_te(_mesh(helical, c_m=5e3))
    rb1 = float(helical.rb1)
    qdot = np.zeros(12)
    qdot[5] = 2.0 / rb1  # 2 m/s along the LoA: large relative velocity
    # inside the gap (teeth centred in the backlash): no force at all, damping included
    out = _force(mesh, 0.0, np.zeros(12), qdot)
    assert abs(float(out.F_n)) < 1e-30 and float(out.gate) < 1e-40
    # in contact: the full damping force c ẋ is there
    q = np.zeros(12)
    q[5] = 4 * B0 / rb1
    out = _force(mesh, 0.0, q, qdot)
    cb = np.cos(float(helical.beta_b))
    np.testing.assert_allclose(out.gate, 1.0, rtol=1e-12)
    xdot = 2.0 * cb - float(jax.grad(mesh.half_gap)(0.0, 0.0))  # the runouts move the gap
    np.testing.assert_allclose(out.delta_m_dot, xdot, rtol=1e-9)
    np.testing.assert_allclose(out.F_n - out.k_m * out.delta_m, mesh.c_m * xdot, rtol=1e-9)


def test_deflection_rate_is_total_time_derivative(helical):
    # Δ̇_m = d/dt Δ_m(t, q0 + t q̇) (TE, runouts and Δa-dependence of V and b included)
    mesh = _mesh(helical)
    rng = np.random.default_rng(3)
    q0 = rng.normal(size=12) * 3e-6
    q0[6] += 1e-5  # some centre-distance offset
    q0 = _near_kink(mesh, 7.3e-4, q0, 0.3 * float(mesh.eps))  # where the gate matters
    qdot = rng.normal(size=12) * 1e-3
    t0, h = 7.3e-4, 1e-9
    dm = lambda s: _force(mesh, t0 + s, q0 + s * qdot, qdot).delta_m
    out = _force(mesh, t0, q0, qdot)
    assert 0.01 < float(out.gate) < 0.99
    np.testing.assert_allclose(out.delta_m_dot, central_difference(dm, 0.0, h), rtol=1e-6)


# --------------------------------------------------------------------------------------------
# gradients
# --------------------------------------------------------------------------------------------


def test_gradients_against_finite_differences(helical):
    mesh = _mesh(helical)
    rng = np.random.default_rng(4)
    t = 4.1e-4
    q0 = rng.normal(size=12) * 2e-6
    q0[6:9] += 3e-5 * np.asarray(mesh.e_c)  # Δa ≈ 30 µm: α_wt and b depend on it
    q0 = jnp.asarray(_near_kink(mesh, t, q0, 0.7 * float(mesh.eps)))  # where the gate matters
    qdot = jnp.asarray(rng.normal(size=12) * 1e-2)
    t = _a(t)

    def F_n(m, q):
        return m.force(t, q, qdot).F_n

    def F_n_jit(m, q):
        return _force(m, t, q, qdot).F_n

    assert 0.05 < float(_force(mesh, t, q0, qdot).gate) < 0.999
    # w.r.t. q (through δ, Δa → α_wt, V, b, k), and w.r.t. every float field of the module
    grad_m, grad_q = eqx.filter_jit(eqx.filter_grad(lambda mq: F_n(*mq)))((mesh, q0))
    h = 2e-10
    fd = np.array(
        [
            central_difference(lambda s, i=i: F_n_jit(mesh, q0.at[i].add(s)), 0.0, h)
            for i in range(12)
        ]
    )
    assert rel_err(grad_q, fd) < 1e-6
    # a pure centre-distance offset (wheel moved along e_c)
    d_ec = jnp.zeros(12).at[6:9].set(mesh.e_c)
    np.testing.assert_allclose(
        grad_q @ d_ec, central_difference(lambda s: F_n_jit(mesh, q0 + s * d_ec), 0.0, h), rtol=1e-6
    )
    # module fields: smoothing width, first TE harmonic amplitude, damping, nominal half gap
    amps = mesh.error.amplitudes
    cases = (
        (lambda m: m.eps, lambda x: x, float(mesh.eps), 1e-3 * float(mesh.eps)),
        (lambda m: m.error.amplitudes, lambda x: amps.at[0].set(x), float(amps[0]), 1e-11),
        (lambda m: m.c_m, lambda x: x, float(mesh.c_m), 1.0),
        (lambda m: m.backlash.b0, lambda x: x, B0, 1e-10),
    )
    for where, put, x0, step in cases:
        ad = np.ravel(np.asarray(where(grad_m)))[0]

        def f(x, where=where, put=put):
            return F_n_jit(eqx.tree_at(where, mesh, put(_a(x))), q0)

        fd1 = central_difference(f, x0, step)
        assert np.isfinite(ad) and ad != 0.0
        np.testing.assert_allclose(ad, fd1, rtol=1e-6)


# --------------------------------------------------------------------------------------------
# jit / vmap, protocol, validation
# --------------------------------------------------------------------------------------------


def test_jit_vmap_batch_equals_loop(helical):
    mesh = _mesh(helical)
    rng = np.random.default_rng(5)
    n = 8
    ts = jnp.asarray(rng.uniform(0, 1e-2, n))
    qs = rng.normal(size=(n, 12)) * 5e-6
    qs[:, 5] += np.linspace(-2, 2, n) * B0 / float(helical.rb1)  # both flanks and the gap
    qs = jnp.asarray(qs)
    qds = jnp.asarray(rng.normal(size=(n, 12)) * 1e-3)

    out = eqx.filter_jit(lambda m, t, q, qd: jax.vmap(m.force)(t, q, qd))(mesh, ts, qs, qds)
    loop = [_force(mesh, ts[i], qs[i], qds[i]) for i in range(n)]
    stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *loop)
    assert tree_allclose(out, stacked, rtol=1e-12, atol=1e-20)
    F = np.asarray(out.F_n)
    assert F[0] < 0 < F[-1]  # back-flank and loaded-flank contact
    # a sweep over a module field: vmap over meshes with different smoothing widths
    epss = jnp.asarray([0.2e-6, 0.4e-6, 0.8e-6])
    meshes = eqx.filter_vmap(lambda e: eqx.tree_at(lambda m: m.eps, mesh, e))(epss)
    Fs = eqx.filter_jit(eqx.filter_vmap(lambda m: m.force(ts[5], qs[5], qds[5]).F_n))(meshes)
    for e, F_e in zip(epss, Fs):
        ref = _force(eqx.tree_at(lambda m: m.eps, mesh, e), ts[5], qs[5], qds[5]).F_n
        np.testing.assert_allclose(F_e, ref, rtol=1e-12)


class _ConstantStiffness(AbstractMeshStiffness):
    """A user stiffness: a subclass of the abstract mesh stiffness defined outside jaxgear."""

    k: jax.Array

    def __call__(self, phase, da):
        return self.k * (1.0 + 0.0 * phase)

    def mean(self, da):
        return self.k


class _NotAStiffness(eqx.Module):
    def __call__(self, phase, da):
        return jnp.asarray(1e9)


def test_any_stiffness_module_is_accepted(spur):
    mesh = gear_mesh(spur, _ConstantStiffness(jnp.asarray(7e8)), omega1=100.0)
    q = jnp.zeros(12).at[5].set(1e-4)
    out = _force(mesh, 0.1, q, jnp.zeros(12))
    np.testing.assert_allclose(out.k_m, 7e8)
    np.testing.assert_allclose(out.F_n, 7e8 * float(spur.rb1) * 1e-4, rtol=1e-12)  # b0 = 0
    np.testing.assert_allclose(
        mesh.linearised_stiffness()[5, 5], 7e8 * float(spur.rb1) ** 2, rtol=1e-12
    )
    # HarmonicMeshStiffness: its mean is the cycle average of its values
    st = _stiffness()
    phases = jnp.arange(64) / 64
    np.testing.assert_allclose(
        jnp.mean(jax.vmap(st, in_axes=(0, None))(phases, 0.0)), st.mean(0.0), rtol=1e-14
    )


def test_construction_under_jit_skips_concrete_checks(spur):
    # traced fields cannot be checked at construction; building inside jit must still work
    mesh = _mesh(spur)

    @jax.jit
    def f(eps):
        m = GearMesh(
            mesh.geometry,
            mesh.stiffness,
            mesh.error,
            mesh.backlash,
            eps,
            mesh.c_m,
            mesh.gamma,
            mesh.omega1,
        )
        return m.eps

    np.testing.assert_allclose(f(0.3e-6), 0.3e-6)


def test_validation_errors(spur):
    st, err = _stiffness(), HarmonicError([], [])
    kw = {"omega1": 100.0, "error": err, "backlash": Backlash(B0)}
    with pytest.raises(ValueError, match=r"eps=-1e-07 m .*must be > 0"):
        gear_mesh(spur, st, eps=-1e-7, **kw)
    with pytest.raises(ValueError, match=r"eps=0.0 m"):
        gear_mesh(spur, st, eps=0.0, **kw)
    with pytest.raises(ValueError, match=r"c_m=-2.0 N\*s/m"):
        gear_mesh(spur, st, c_m=-2.0, **kw)
    with pytest.raises(ValueError, match=r"gamma=nan must be finite"):
        gear_mesh(spur, st, gamma=float("nan"), **kw)
    with pytest.raises(ValueError, match=r"omega1=inf must be finite"):
        gear_mesh(spur, st, omega1=float("inf"), error=err)
    with pytest.raises(ValueError, match=r"flank=2 must be \+1"):
        gear_mesh(spur, st, flank=2, **kw)
    with pytest.raises(ValueError, match=r"flank=0"):
        line_of_action(0.3, 0.0, 0.0, 0.05, 0.1, 0)
    with pytest.raises(ValueError, match=r"b0=-1e-06 m .*must be >= 0"):
        Backlash(-1e-6)
    with pytest.raises(
        ValueError, match=r"\|runout1\| \+ \|runout2\| = 3.*e-05 m must not exceed b0=2e-05"
    ):
        Backlash(2e-5, runout1=1e-5, runout2=-2e-5)
    with pytest.raises(ValueError, match=r"runout2_phase=nan must be finite"):
        Backlash(2e-5, runout2_phase=float("nan"))
    with pytest.raises(
        ValueError, match=r"amplitudes \(shape \(2,\)\) and phases \(shape \(1,\)\)"
    ):
        HarmonicError([1e-6, 2e-6], [0.0])
    with pytest.raises(ValueError, match=r"runout1=nan must be finite"):
        HarmonicError([], [], runout1=float("nan"))
    with pytest.raises(ValueError, match=r"k_mean=-5.0 N/m must be > 0"):
        HarmonicMeshStiffness(-5.0, [], [])
    with pytest.raises(
        ValueError, match=r"sum \|amplitudes\| = 1.2 N/m must be smaller than k_mean=1.0"
    ):
        HarmonicMeshStiffness(1.0, [0.7, -0.5], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"give either c_m=1.0 N\*s/m or zeta=0.1"):
        gear_mesh(spur, st, c_m=1.0, zeta=0.1, I1=1.0, I2=1.0, **kw)
    with pytest.raises(
        ValueError, match=r"zeta=0.1 needs the polar inertias I1 and I2 \(got I1=None"
    ):
        gear_mesh(spur, st, zeta=0.1, I2=1.0, **kw)
    with pytest.raises(ValueError, match=r"I2=-1.0 must be finite and > 0"):
        gear_mesh(spur, st, zeta=0.1, I1=1.0, I2=-1.0, **kw)
    with pytest.raises(ValueError, match=r"stiffness must be an AbstractMeshStiffness .*got _NotAStiffness"):
        gear_mesh(spur, _NotAStiffness(), **kw)


def test_default_smoothing_width(spur):
    st = _stiffness()
    m = gear_mesh(spur, st, omega1=100.0, backlash=Backlash(B0))
    np.testing.assert_allclose(m.eps, 0.01 * B0, rtol=1e-14)
    m0 = gear_mesh(spur, st, omega1=100.0)
    assert float(m0.eps) > 0 and float(m0.backlash.b0) == 0.0 and float(m0.c_m) == 0.0


def test_radial_separation_opens_both_flanks_once(helical):
    # Moving the wheel away by Δa opens the loaded and the back flank each by
    # Δa sin α_wt cos β_b (to first order): the centre-distance term is counted once.
    mesh = _mesh(helical)
    g = mesh.geometry
    da = 2e-6
    n_r = float(np.sin(float(mesh.operating_pressure_angle(0.0))) * np.cos(float(g.beta_b)))
    for sign in (+1.0, -1.0):  # loaded flank / back flank in contact
        q = np.zeros(12)
        q[5] = sign * 3.0 * float(mesh.backlash.b0) / float(_projection(mesh, 0.0)[5])
        q_moved = q.copy()
        q_moved[6:9] += da * np.asarray(mesh.e_c)
        d0 = float(_force(mesh, 0.0, q, np.zeros(12)).delta_m)
        d1 = float(_force(mesh, 0.0, q_moved, np.zeros(12)).delta_m)
        # the contact deflection shrinks in magnitude by Δa n_r on either flank
        np.testing.assert_allclose(abs(d0) - abs(d1), da * n_r, rtol=2e-3)
