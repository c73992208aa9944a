"""Mesh phasing of gear trains (docs/gear-trains.md#mesh-phasing): the phase between the two
meshes of an idler by hand and from an explicit involute construction, its application to
each mesh's stiffness, contact and TE cycles, and phase 0 where the geometry gives a whole
number of base pitches."""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _train_fixtures import idler_train, pair
from scipy.optimize import brentq

from jaxgear import build_train
from jaxgear.case import CaseError
from jaxgear.gear.mesh import HarmonicMeshStiffness
from jaxgear.gear.runtime import RuntimeMesh
from jaxgear.train import TrainMesh, operating_centre_distance


def _frac(x):
    return x % 1.0


def _cdist(a, b):
    """Distance of two phases on the unit circle of mesh cycles."""
    d = (a - b) % 1.0
    return min(d, 1.0 - d)


@pytest.mark.parametrize("zi, gammas, expect", [
    (41, (0.0, 0.0), 0.0),    # collinear, odd idler: the opposite tooth gap faces the tooth
    (40, (0.0, 0.0), 0.5),    # collinear, even idler: half a base pitch
    (41, (0.0, 90.0), 0.25),
    (41, (30.0, 90.0), None),
    (40, (-20.0, 135.0), None),
])
def test_idler_phase_by_hand(zi, gammas, expect):
    """A spur idler without profile shift, driven on one flank by mesh 1 and driving with
    the other in mesh 2: its teeth are half a pitch thick at the pitch circle (α_w = α), so by
    hand Δφ = (z/2π)(γ2 − γ1 − π) + 1/2 (the mate of mesh 1 sits at γ1 + π seen from the
    idler, the idler turns clockwise, the two loaded flanks are a tooth thickness apart)."""
    t = idler_train(teeth=(23, zi, 57), gammas=gammas)
    g1, g2 = map(math.radians, gammas)
    hand = _frac(zi / (2 * math.pi) * (g2 - g1 - math.pi) + 0.5)
    if expect is not None:
        assert hand == pytest.approx(expect, abs=1e-12)
    ph = t.mesh_phases()
    assert ph[0] == 0.0
    assert _cdist(ph[1], hand) < 1e-12


def _loaded_flank_phase(z, rb, psi_b, clock, spin, driving, theta, r_w):
    """The mesh phase of a gear in one mesh from an explicit involute construction.

    Teeth centred at `clock + 2πn/z`; each flank an involute of the base circle `rb`
    starting `psi_b/2` from the tooth centre and curling towards it; the loaded flank is the
    leading one (in the sense `spin`) where the gear drives, the trailing one where it is
    driven. The phase is the angle the gear has turned since a loaded flank crossed the
    pitch point (radius `r_w` on the line of centres at `theta`), in tooth pitches.
    """
    side = spin if driving else -spin  # +1: the flank on the counter-clockwise side

    def point(u, b0):  # involute from base angle b0, unwinding towards the tooth centre
        tau = b0 - side * u
        e = np.array([math.cos(tau), math.sin(tau)])
        tvec = np.array([-math.sin(tau), math.cos(tau)])
        return rb * (e + side * u * tvec)

    b0 = clock + side * psi_b / 2
    u = brentq(lambda u: np.linalg.norm(point(u, b0)) - r_w, 0.0, 2.0)
    p = point(u, b0)
    beta = math.atan2(p[1], p[0])  # the flank's polar angle at the pitch circle
    return _frac(z / (2 * math.pi) * spin * (beta - theta))


@pytest.mark.parametrize("shifts, helix", [((0.0, 0.0, 0.0), 0.0), ((0.3, 0.15, -0.2), 0.0),
                                           ((0.25, -0.1, 0.4), 20.0)])
def test_idler_phase_against_explicit_involutes(shifts, helix):
    """Profile-shifted (operating pressure angles ≠ 20°, different in the two meshes) and
    helical idlers: the phase of the second mesh against the first equals the explicit
    involute construction (transverse section, numerical pitch-circle crossings)."""
    xa, xi, xb = shifts
    za, zi, zb = 23, 40, 57
    gammas = (35.0, 118.0)

    def pr(z1, z2, x1, x2, g, h):
        return dataclasses.replace(pair(z1, z2, gamma_deg=g, helix_deg=h), profile_shift1=x1,
                                   profile_shift2=x2)

    meshes = (TrainMesh("m1", "g_in", "g_idler", pr(za, zi, xa, xi, gammas[0], helix)),
              TrainMesh("m2", "g_idler", "g_out", pr(zi, zb, xi, xb, gammas[1], -helix)))
    t = idler_train(teeth=(za, zi, zb), gammas=gammas, meshes=meshes)
    gp = meshes[0].pair
    alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
    m_t = gp.module_n / math.cos(gp.helix_angle)
    rb = 0.5 * m_t * zi * math.cos(alpha_t)
    # base tooth thickness angle: the pitch-circle thickness m_t(π/2 + 2x tan α_n) over the
    # pitch radius, plus the involute of α_t on each side
    psi_b = (math.pi / 2 + 2 * xi * math.tan(gp.pressure_angle_n)) * m_t / (0.5 * m_t * zi) + 2 * (
        math.tan(alpha_t) - alpha_t)
    spin = -1  # the idler turns against the input
    clock = 0.1234  # any clocking: only the difference is geometry
    rw = [operating_centre_distance(m.pair) * zi / (m.pair.teeth1 + m.pair.teeth2)
          for m in meshes]
    thetas = (math.radians(gammas[0]) + math.pi, math.radians(gammas[1]))
    p1 = _loaded_flank_phase(zi, rb, psi_b, clock, spin, False, thetas[0], rw[0])
    p2 = _loaded_flank_phase(zi, rb, psi_b, clock, spin, True, thetas[1], rw[1])
    ph = t.mesh_phases()
    assert _cdist(ph[1] - ph[0], p2 - p1) < 1e-9


def test_gear_tooth_form_must_agree():
    m = idler_train().meshes
    bad = (m[0], dataclasses.replace(m[1], pair=dataclasses.replace(m[1].pair,
                                                                    profile_shift1=0.2)))
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.pair = 'm2': gear 'g_idler'"):
        idler_train(meshes=bad)


def _with_ripple(el, amp=0.3):
    """The element with a harmonic stiffness (mean of the ISO one, fm and 2fm ripple) so that
    the phase shows."""
    k = float(el.mesh.stiffness.mean(0.0))
    st = HarmonicMeshStiffness(k, jnp.array([amp * k, 0.1 * k]), jnp.array([0.4, -1.1]))
    return eqx.tree_at(lambda e: e.mesh.stiffness, el, st)


def test_phase_applied_to_stiffness_te_and_runtime():
    te = {"te_amplitudes": (2e-6, 0.5e-6), "te_phases": (0.3, 1.0)}
    """The idler's second mesh element at its phase (made as the train's build makes it; the
    build's use of the phases: test_whole_base_pitches_recover_phase_zero)."""
    from jaxgear import _build as B

    t = idler_train(teeth=(23, 41, 57), gammas=(0.0, 90.0))
    phi = t.mesh_phases()
    assert phi[1] == pytest.approx(0.25, abs=1e-12)
    gp = dataclasses.replace(t.meshes[1].pair, **te)
    geom = B._pair_geometry(gp, "m2")
    da_max = B.DA_MAX_MODULES * gp.module_n
    mesh = B._pair_mesh(gp, geom, None, omega1=-900.0, gamma=gp.position_angle, flank=-1,
                        I1=1e-3, I2=2e-3, da_max=da_max, where="m2", phase0=phi[1])
    el1 = B._mesh_element(gp, geom, mesh, da_max)
    assert el1.mesh.phase0 == phi[1]
    f = float(el1.mesh.f_m)
    assert f == pytest.approx(41 * 900.0 / (2 * math.pi))
    ts = np.linspace(0.0, 2.0 / f, 7)
    e_hand = [sum(a * math.cos(2 * math.pi * (k + 1) * (f * tt + phi[1]) + p)
                  for k, (a, p) in enumerate(zip(*te.values()))) for tt in ts]
    # TE: every mesh harmonic k moved by 2πk φ0
    np.testing.assert_allclose(jax.jit(jax.vmap(el1.mesh.transmission_error))(jnp.asarray(ts)), e_hand,
                               rtol=1e-12, atol=1e-18)
    el1 = _with_ripple(el1)
    q = jnp.zeros(12).at[1].set(-3e-6)
    qd = jnp.zeros(12).at[5].set(1e-3)
    tj = jnp.asarray(ts)
    k_out = jax.jit(jax.vmap(lambda tt: el1.outputs(tt, q, qd)["stiffness"]))(tj)
    k_hand = jax.jit(jax.vmap(lambda tt: el1.mesh.stiffness(f * tt + phi[1], 0.0)))(tj)
    np.testing.assert_allclose(k_out, k_hand, rtol=1e-12)
    rt = eqx.filter_jit(RuntimeMesh.from_mesh)(el1.mesh, el1.da_max)
    g_rt = jax.jit(jax.vmap(lambda tt: rt.generalized_force(tt, q, qd)))(tj)
    g_ref = jax.jit(jax.vmap(
        lambda tt: el1.mesh.force(tt, q, qd, da_max=el1.da_max).generalized_force))(tj)
    np.testing.assert_allclose(g_rt, g_ref, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(g_ref))))


def test_whole_base_pitches_recover_phase_zero():
    """Collinear, odd idler: the formula gives a whole number of pitches, so every mesh is at
    phase 0 (the model of `mesh_phasing = False`); an even idler is half a pitch off, and
    that phase (in its stiffness cycle and TE) is the only difference of the built models."""
    odd = idler_train(teeth=(23, 41, 57), gammas=(0.0, 0.0))
    assert odd.mesh_phases() == (0.0, 0.0)
    assert dataclasses.replace(odd, mesh_phasing=False).mesh_phases() == (0.0, 0.0)
    te = {"te_amplitudes": (2e-6,), "te_phases": (0.3,)}
    even = idler_train(teeth=(23, 40, 57), gammas=(0.0, 0.0))
    even = dataclasses.replace(even, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(m.pair, **te)) for m in even.meshes))
    assert even.mesh_phases() == (0.0, 0.5)
    a = build_train(even)
    b = build_train(dataclasses.replace(even, mesh_phasing=False))
    assert a.meshes[0].mesh.phase0 == 0.0 and a.meshes[1].mesh.phase0 == 0.5
    assert b.meshes[1].mesh.phase0 == 0.0
    np.testing.assert_allclose(a.meshes[1].mesh.error.phases, [0.3 + math.pi])
    a0 = eqx.tree_at(lambda m: m.extra_meshes[0].mesh, a,
                     dataclasses.replace(a.extra_meshes[0].mesh, phase0=0.0,
                                         error=b.extra_meshes[0].mesh.error))
    assert bool(eqx.tree_equal(a0, dataclasses.replace(b, case=even)))


@pytest.mark.slow
def test_idler_stiffness_fluctuation_phase():
    """Measured ~50 s (two potential-energy stiffness fits). Equal pairs (41/41/41) on an idler
    at 90°: the two meshes' stiffness cycles are the same curve, the second a quarter of a
    mesh period ahead (Δφ = 41(−1/4) + 1/2 = 0.25 by hand), at the mesh frequency lines."""
    t = idler_train(teeth=(41, 41, 41), gammas=(0.0, 90.0))
    t = dataclasses.replace(t, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(
            m.pair, stiffness_model="potential_energy", bore_diameter1=0.03, bore_diameter2=0.03))
        for m in t.meshes))  # the same gear bodies in both meshes: the same stiffness curve
    model = build_train(t)
    f = model.mesh_frequencies[0]
    assert model.mesh_frequencies[1] == pytest.approx(f)
    n = 64
    ts = np.arange(n) / (n * f)
    q = jnp.zeros(12)
    k = [np.array([float(el.outputs(tt, q, q)["stiffness"]) for tt in ts]) for el in model.meshes]
    c = [np.fft.rfft(x)[1] for x in k]
    assert abs(c[0]) > 1e-3 * np.mean(k[0]) * n  # a ripple to phase
    lag = _frac(np.angle(c[1] / c[0]) / (2 * np.pi))
    assert _cdist(lag, 0.25) < 1e-6
