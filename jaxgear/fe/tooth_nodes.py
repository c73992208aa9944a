"""Tooth-surface condensation nodes of a (helical) gear body (build time, docs/shafts.md#tooth-surface-condensation-nodes)."""

from __future__ import annotations

import math

import numpy as np

from .beam import Real

__all__ = ["tooth_surface_nodes"]


def tooth_surface_nodes(
    z: Real,
    m_n: Real,
    beta: Real,
    b: Real,
    x: Real = 0.0,
    *,
    z0: Real = 0.0,
) -> np.ndarray:
    """Three condensation nodes per tooth along the helix on the pitch cylinder (docs/shafts.md#tooth-surface-condensation-nodes).

    In the gear's local frame (z on the bore axis, face from `z0` to `z0 + b`):

    $$r_p = \\frac{z\\, m_n}{2\\cos\\beta},\\quad d = 2 r_p,\\quad p_z = \\frac{\\pi d}{\\tan\\beta},
    \\quad \\Delta\\theta = \\frac{2\\pi b}{3 p_z} = \\frac{2 b \\tan\\beta}{3 d}$$

    $$\\varphi_{ij} = \\frac{2\\pi(i-1)}{z} + \\Delta\\theta\\,(j - \\tfrac12),\\quad
    x_{ij} = r\\cos\\varphi_{ij},\\ y_{ij} = r\\sin\\varphi_{ij},\\
    z_{ij} = z_0 + \\frac{b(j-1)}{3} + \\frac{b}{6}$$

    for teeth $i = 1..z$ and nodes $j = 1..3$ (axial positions b/6, b/2, 5b/6). A right-hand
    helix has β > 0 (φ grows with z); a left-hand helix is given by β < 0, which flips the sign
    of Δθ; β = 0 is a spur gear (Δθ = 0). The node radius is
    $r = r_p + x\\, m_n$: with profile shift the whole tooth (tip and root circles) moves out by
    $x m_n$, so the nodes stay at the same relative tooth height; for x = 0 they lie on the
    reference pitch cylinder $r_p$ of docs/shafts.md#tooth-surface-condensation-nodes. The lead $p_z$ (a property of the helix)
    is that of the reference cylinder.

    **Arguments:**

    - `z`: number of teeth (integer ≥ 1).
    - `m_n`: normal module, m (> 0).
    - `beta`: reference helix angle, rad, |β| < π/2 (sign = hand).
    - `b`: face width, m (> 0).
    - `x`: profile shift coefficient (dimensionless); nodes at radius `r_p + x m_n`.
    - `z0`: axial position of the face start in the local frame, m.

    **Returns:**

    Node coordinates, m, shape `(z, 3, 3)`: `[tooth i, node j, (x, y, z)]`.
    """
    if isinstance(z, bool) or int(z) != z or z < 1:
        raise ValueError(f"z={z!r} (number of teeth) must be an integer ≥ 1")
    z = int(z)
    m_n, beta, b, x, z0 = (float(v) for v in (m_n, beta, b, x, z0))
    if not (math.isfinite(m_n) and m_n > 0):
        raise ValueError(f"m_n={m_n!r} m (normal module) must be positive")
    if not (math.isfinite(beta) and abs(beta) < 0.5 * math.pi):
        raise ValueError(f"beta={beta!r} rad (helix angle) must satisfy |beta| < pi/2")
    if not (math.isfinite(b) and b > 0):
        raise ValueError(f"b={b!r} m (face width) must be positive")
    r_p = z * m_n / (2.0 * math.cos(beta))
    r = r_p + x * m_n
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"x={x!r}: node radius r_p + x m_n = {r!r} m must be positive")
    if not math.isfinite(z0):
        raise ValueError(f"z0={z0!r} m must be finite")
    d = 2.0 * r_p
    dtheta = 2.0 * b * math.tan(beta) / (3.0 * d)  # = 2π b / (3 p_z), finite for β = 0
    i = np.arange(z)[:, None]
    j = np.arange(1, 4)[None, :]
    phi = 2.0 * np.pi * i / z + dtheta * (j - 0.5)
    zz = np.broadcast_to(z0 + b * (j - 1) / 3.0 + b / 6.0, phi.shape)
    return np.stack([r * np.cos(phi), r * np.sin(phi), zz], axis=-1)
