"""Timoshenko beam element: closed-form statics, rigid-body invariants, inertia, gyroscopics."""

import numpy as np
import pytest

from jaxgear.fe.beam import beam_gyroscopic, section_properties, shear_coefficient, timoshenko_beam
from jaxgear.fe.condense import rigid_body_vectors

E, NU, RHO = 2.1e11, 0.3, 7850.0
G_MOD = E / (2 * (1 + NU))


def _assemble(n_el, length, d_outer, d_inner=0.0):
    """Uniform beam of n_el equal elements along z (dense K)."""
    K = np.zeros((6 * (n_el + 1), 6 * (n_el + 1)))
    Ke, _ = timoshenko_beam(length / n_el, E, NU, RHO, d_outer, d_inner)
    for e in range(n_el):
        K[6 * e : 6 * e + 12, 6 * e : 6 * e + 12] += Ke
    return K


def _cantilever_tip(K, F_tip):
    """Clamp node 0, load the last node with the 6-vector F_tip; return tip displacements."""
    free = np.arange(6, K.shape[0])
    F = np.zeros(K.shape[0])
    F[-6:] = F_tip
    u = np.zeros(K.shape[0])
    u[free] = np.linalg.solve(K[np.ix_(free, free)], F[free])
    return u[-6:]


@pytest.mark.parametrize(
    "length, d_outer, d_inner",
    [(0.8, 0.04, 0.0), (0.1, 0.05, 0.0), (0.06, 0.05, 0.03)],  # slender, stubby, stubby hollow
)
@pytest.mark.parametrize("n_el", [1, 3])
def test_cantilever_tip_load_closed_form(length, d_outer, d_inner, n_el):
    """Tip deflection PL³/3EI + PL/κGA, tip rotation PL²/2EI, axial PL/EA, twist TL/GJ (exact)."""
    A, I, J = section_properties(d_outer, d_inner)
    kappa = shear_coefficient(NU, d_outer, d_inner)
    P, T = 1.0e3, 50.0
    K = _assemble(n_el, length, d_outer, d_inner)
    delta = P * length**3 / (3 * E * I) + P * length / (kappa * G_MOD * A)
    rot = P * length**2 / (2 * E * I)

    ux = _cantilever_tip(K, [P, 0, 0, 0, 0, 0])
    uy = _cantilever_tip(K, [0, P, 0, 0, 0, 0])
    uz = _cantilever_tip(K, [0, 0, P, 0, 0, T])
    # x–z plane: ux pairs with +θy; y–z plane: uy pairs with −θx.
    np.testing.assert_allclose(ux[[0, 4]], [delta, rot], rtol=1e-10)
    np.testing.assert_allclose(uy[[1, 3]], [delta, -rot], rtol=1e-10)
    np.testing.assert_allclose(
        uz[[2, 5]], [P * length / (E * A), T * length / (G_MOD * J)], rtol=1e-10
    )
    # No spurious coupling between planes / axial / torsion.
    assert np.max(np.abs(ux[[1, 2, 3, 5]])) < 1e-12 * delta


def test_stubby_beam_needs_shear_term():
    """For L/d = 2 Euler–Bernoulli (PL³/3EI) misses the tip deflection by more than 5 %."""
    length, d = 0.1, 0.05
    _, I, _ = section_properties(d)
    K = _assemble(1, length, d)
    u = _cantilever_tip(K, [1.0, 0, 0, 0, 0, 0])
    eb = length**3 / (3 * E * I)
    assert abs(eb - u[0]) / u[0] > 0.05
    # ... and the slender case does not (shear term < 0.5 %).
    length = 1.0
    u = _cantilever_tip(_assemble(1, length, d), [1.0, 0, 0, 0, 0, 0])
    assert abs(length**3 / (3 * E * I) - u[0]) / u[0] < 0.005


def test_shear_coefficient_published_values():
    """Cowper (1966): solid circle 6(1+ν)/(7+6ν) (= 0.886 at ν = 0.3), thin tube 2(1+ν)/(4+3ν)."""
    assert shear_coefficient(0.3, 0.05) == pytest.approx(6 * 1.3 / (7 + 1.8), rel=1e-12)
    assert shear_coefficient(0.3, 0.05) == pytest.approx(0.886, abs=5e-4)
    for nu in (0.0, 0.3, 0.45):
        thin = shear_coefficient(nu, 1.0, 1.0 - 1e-6)
        assert thin == pytest.approx(2 * (1 + nu) / (4 + 3 * nu), rel=1e-5)
    # hollow lies between the two limits
    mid = shear_coefficient(0.3, 0.05, 0.025)
    assert 2 * 1.3 / (4 + 0.9) < mid < 6 * 1.3 / (7 + 1.8)


def test_element_rigid_body_modes_and_definiteness():
    length, do, di = 0.07, 0.05, 0.02
    K, M = timoshenko_beam(length, E, NU, RHO, do, di)
    R = rigid_body_vectors([[0, 0, 0], [0, 0, length]])
    assert np.max(np.abs(K @ R)) < 1e-12 * np.max(np.abs(K))
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-12 * np.max(np.abs(K)))
    ev = np.linalg.eigvalsh(K)
    assert np.all(ev[:6] < 1e-12 * ev[-1]) and np.all(ev[6:] > 1e-8 * ev[-1])
    np.testing.assert_allclose(M, M.T, atol=0)
    assert np.linalg.eigvalsh(M)[0] > 0


def test_element_mass_gives_exact_rigid_body_inertia():
    """Rigid motions are in the interpolation space, so RᵀMR is the exact rigid-body inertia.

    Mass ρAL, first moment ρAL·L/2, inertia about x through node 1 ρAL³/3 + ρIL,
    polar ρJL (the beam from z = 0 to L).
    """
    length, do, di = 0.09, 0.06, 0.025
    _, M = timoshenko_beam(length, E, NU, RHO, do, di)
    A, I, J = section_properties(do, di)
    R = rigid_body_vectors([[0, 0, 0], [0, 0, length]])
    MR = R.T @ M @ R
    m = RHO * A * length
    expected = np.zeros((6, 6))
    expected[:3, :3] = m * np.eye(3)
    # translation x with rotation y: Σ m (e_y × p)_x = m z_c; translation y with rotation x: −m z_c
    expected[0, 4] = expected[4, 0] = m * length / 2
    expected[1, 3] = expected[3, 1] = -m * length / 2
    Ixx = RHO * A * length**3 / 3 + RHO * I * length
    expected[3, 3] = expected[4, 4] = Ixx
    expected[5, 5] = RHO * J * length
    np.testing.assert_allclose(MR, expected, rtol=0, atol=1e-12 * Ixx + 1e-14 * m)


@pytest.mark.parametrize("with_shear", [True, False])
def test_gyroscopic_skew_and_rigid_disk_convention(with_shear):
    """G skew; on rigid tilts it is that of a disk of polar inertia ρJL: G[θx,θy] = +Ip."""
    length, do, di = 0.05, 0.08, 0.03
    kw = {"E": E, "nu": NU} if with_shear else {}
    G = beam_gyroscopic(length, RHO, do, di, **kw)
    _, _, J = section_properties(do, di)
    np.testing.assert_array_equal(G, -G.T)
    R = rigid_body_vectors([[0, 0, 0], [0, 0, length]])
    RGR = R.T @ G @ R
    Ip = RHO * J * length
    assert RGR[3, 4] == pytest.approx(Ip, rel=1e-12)
    assert RGR[4, 3] == pytest.approx(-Ip, rel=1e-12)
    mask = np.ones((6, 6), bool)
    mask[3, 4] = mask[4, 3] = False
    assert np.max(np.abs(RGR[mask])) < 1e-12 * Ip
    # no coupling into axial or torsional DOFs
    assert np.max(np.abs(G[[2, 5, 8, 11]])) == 0.0


def test_zero_density_gives_zero_inertia():
    K, M = timoshenko_beam(0.04, E, NU, 0.0, 0.05)
    G = beam_gyroscopic(0.04, 0.0, 0.05, E=E, nu=NU)
    assert np.max(np.abs(M)) == 0.0 and np.max(np.abs(G)) == 0.0
    assert np.max(np.abs(K)) > 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"length": 0.0}, "length=0.0"),
        ({"length": -0.1}, "length=-0.1"),
        ({"d_outer": 0.0}, "d_outer=0.0"),
        ({"d_outer": -0.02}, "d_outer=-0.02"),
        ({"d_inner": 0.05}, "d_inner=0.05 m must be smaller than d_outer=0.04 m"),
        ({"d_inner": -0.01}, "d_inner=-0.01"),
        ({"E": -1.0}, "E=-1.0"),
        ({"nu": 0.5}, "nu=0.5"),
        ({"rho": -1.0}, "rho=-1.0"),
        ({"kappa": 0.0}, "kappa=0.0"),
    ],
)
def test_bad_input_raises(kwargs, match):
    args = {"length": 0.1, "E": E, "nu": NU, "rho": RHO, "d_outer": 0.04, "d_inner": 0.0, "kappa": None}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        timoshenko_beam(**args)


def test_bad_input_gyroscopic_and_shear():
    with pytest.raises(ValueError, match="d_outer=0.0"):
        beam_gyroscopic(0.1, RHO, 0.0)
    with pytest.raises(ValueError, match="give both E and nu"):
        beam_gyroscopic(0.1, RHO, 0.04, E=E)
    with pytest.raises(ValueError, match="d_inner=0.04 m must be smaller than d_outer=0.04 m"):
        shear_coefficient(0.3, 0.04, 0.04)
