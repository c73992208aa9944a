"""Tooth-surface condensation nodes (docs/gear-mesh.md)."""

import math

import numpy as np
import pytest

from jaxgear.fe.tooth_nodes import tooth_surface_nodes

# the reference pinion of docs/gear-mesh.md (the AGB pinion): m_n 4.25 mm, z 23, β 15°, b 70 mm -> r1 = 50.599 mm.
M_N, Z, BETA, B = 4.25e-3, 23, math.radians(15.0), 70e-3


def test_count_radius_axial_positions():
    X = tooth_surface_nodes(Z, M_N, BETA, B)
    assert X.shape == (Z, 3, 3)
    assert X.reshape(-1, 3).shape[0] == 3 * Z
    r = np.hypot(X[..., 0], X[..., 1])
    np.testing.assert_allclose(r, Z * M_N / (2 * math.cos(BETA)), rtol=1e-14)
    np.testing.assert_allclose(r, 50.599e-3, atol=0.5e-6)  # the worked value
    np.testing.assert_allclose(
        X[..., 2], np.broadcast_to([B / 6, B / 2, 5 * B / 6], (Z, 3)), rtol=1e-14
    )


def _angles(X):
    return np.unwrap(np.arctan2(X[..., 1], X[..., 0]), axis=1)


def test_angular_spacing_follows_helix_lead():
    X = tooth_surface_nodes(Z, M_N, BETA, B)
    d = Z * M_N / math.cos(BETA)
    p_z = math.pi * d / math.tan(BETA)
    dtheta = 2 * math.pi * B / (3 * p_z)
    phi = _angles(X)
    np.testing.assert_allclose(np.diff(phi, axis=1), dtheta, rtol=1e-12)
    # first node of tooth 1 at Δθ/2; teeth 2π/z apart
    assert phi[0, 0] == pytest.approx(dtheta / 2, rel=1e-12)
    np.testing.assert_allclose(np.diff(np.unwrap(phi[:, 0])), 2 * math.pi / Z, rtol=1e-12)
    # the nodes lie on one helix of lead p_z through φ = 0 at z = 0: φ = 2π z / p_z
    np.testing.assert_allclose(phi[0], 2 * math.pi * X[0, :, 2] / p_z, rtol=1e-12)


def test_left_hand_and_spur():
    right = tooth_surface_nodes(Z, M_N, BETA, B)
    left = tooth_surface_nodes(Z, M_N, -BETA, B)
    # left hand: mirror of the right-hand helix in the x–z plane for tooth 1
    np.testing.assert_allclose(left[0, :, 1], -right[0, :, 1], rtol=1e-12)
    np.testing.assert_allclose(
        np.diff(_angles(left), axis=1), -np.diff(_angles(right), axis=1), rtol=1e-12
    )
    spur = tooth_surface_nodes(20, 3e-3, 0.0, 30e-3)
    np.testing.assert_allclose(np.diff(_angles(spur), axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.hypot(spur[..., 0], spur[..., 1]), 30e-3, rtol=1e-14)


def test_profile_shift_moves_nodes_out():
    X = tooth_surface_nodes(Z, M_N, BETA, B, x=0.3)
    np.testing.assert_allclose(
        np.hypot(X[..., 0], X[..., 1]), Z * M_N / (2 * math.cos(BETA)) + 0.3 * M_N, rtol=1e-14
    )


@pytest.mark.parametrize(
    "args, match",
    [
        ((0, M_N, BETA, B), "z=0"),
        ((2.5, M_N, BETA, B), "z=2.5"),
        ((Z, -1e-3, BETA, B), "m_n=-0.001"),
        ((Z, M_N, math.pi / 2, B), "beta="),
        ((Z, M_N, BETA, 0.0), "b=0.0"),
    ],
)
def test_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        tooth_surface_nodes(*args)
