"""3D Timoshenko beam element matrices for shafts (build time, docs/shafts.md#timoshenko-beam-element).

The element lies along its local z axis from node 1 (z = 0) to node 2 (z = L). DOFs are
``[ux uy uz θx θy θz]`` of node 1 then node 2 (12 in all). Sign conventions (right-handed
rotations about the axes):

- bending in the x–z plane: ux with θy, $u_x' = \\theta_y$ for a shear-rigid beam
  (a rotation θy about y moves a point at axial distance z by $+\\theta_y z$ along x);
- bending in the y–z plane: uy with θx, $u_y' = -\\theta_x$;
- shear strains $\\gamma_{xz} = u_x' - \\theta_y$, $\\gamma_{yz} = u_y' + \\theta_x$.

The interpolation is the exact static solution of the Timoshenko beam (Friedman & Kosmatka,
*Computers & Structures* 47 (1993) 473–481), with $\\Phi = 12EI/(\\kappa G A L^2)$, so the
stiffness is exact for end loads and there is no shear locking; the consistent mass
(translational plus rotary inertia) and the gyroscopic matrix use the same interpolation.
Axial motion and torsion are linear (consistent mass ρAL/6·[2 1; 1 2], ρJL/6·[2 1; 1 2]).

Gyroscopic convention (project-wide): $M\\ddot q + (C + \\Omega G)\\dot q + Kq = F$ for spin Ω
about +z; for a rigid disk $G[\\theta_x,\\theta_y] = +I_p$, $G[\\theta_y,\\theta_x] = -I_p$.
A beam slice dz is such a disk with $dI_p = \\rho J\\,dz$, hence
$G = \\rho J \\int (N_{\\theta x}^\\mathsf{T} N_{\\theta y} - N_{\\theta y}^\\mathsf{T} N_{\\theta x})\\,dz$.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import ArrayLike

#: A real build-time scalar (Python or NumPy number).
Real = float | int | np.floating | np.integer
#: Array-like build-time input (arrays, scalars, nested lists/tuples).
ArrayIn = ArrayLike | Sequence[Any]

__all__ = [
    "beam_gyroscopic",
    "cowper_kappa",
    "element_matrices",
    "element_matrices_xp",
    "section_properties",
    "shear_coefficient",
    "timoshenko_beam",
]

# 4-point Gauss–Legendre on [0, 1]: exact for the degree-6 integrands (cubic × cubic).
_GX, _GW = np.polynomial.legendre.leggauss(4)
_XI = 0.5 * (_GX + 1.0)
_WQ = 0.5 * _GW


def _check_positive(name: str, value, *, allow_zero: bool = False) -> None:
    v = np.asarray(value, dtype=float)
    bad = ~np.isfinite(v) | ((v < 0) if allow_zero else (v <= 0))
    if np.any(bad):
        shown = float(v[bad].flat[0]) if v.ndim else float(v)
        rel = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name}={shown!r} must be finite and {rel}")


def _check_section(nu, d_outer, d_inner) -> None:
    nu_a = np.asarray(nu, dtype=float)
    if np.any(~np.isfinite(nu_a) | (nu_a <= -1.0) | (nu_a >= 0.5)):
        raise ValueError(f"nu={float(np.ravel(nu_a)[0])!r} (Poisson's ratio) must lie in (-1, 0.5)")
    _check_positive("d_outer", d_outer)
    _check_positive("d_inner", d_inner, allow_zero=True)
    do, di = np.broadcast_arrays(np.asarray(d_outer, float), np.asarray(d_inner, float))
    if np.any(di >= do):
        i = np.flatnonzero(np.ravel(di >= do))[0]
        raise ValueError(
            f"d_inner={float(np.ravel(di)[i])!r} m must be smaller than "
            f"d_outer={float(np.ravel(do)[i])!r} m"
        )


def shear_coefficient(nu: Real, d_outer: Real, d_inner: Real = 0.0) -> float:
    """Timoshenko shear coefficient κ of a solid or hollow circular section.

    Cowper (1966), "The shear coefficient in Timoshenko's beam theory", *J. Appl. Mech.* 33,
    335–340, Table 1, hollow circle with $m = d_i / d_o$:

    $$\\kappa = \\frac{6(1+\\nu)(1+m^2)^2}{(7+6\\nu)(1+m^2)^2 + (20+12\\nu)m^2}$$

    which gives $6(1+\\nu)/(7+6\\nu)$ for a solid section and $2(1+\\nu)/(4+3\\nu)$ for a
    thin-walled tube.

    **Arguments:**

    - `nu`: Poisson's ratio, in (-1, 0.5).
    - `d_outer`: outer diameter, m (> 0).
    - `d_inner`: inner (bore) diameter, m (0 ≤ d_inner < d_outer).

    **Returns:**

    κ, dimensionless.
    """
    _check_section(nu, d_outer, d_inner)
    return float(cowper_kappa(nu, d_outer, d_inner))


def section_properties(d_outer: ArrayIn, d_inner: ArrayIn = 0.0):
    """Area and second moments of a (hollow) circular section.

    $A = \\pi(d_o^2 - d_i^2)/4$, $I = \\pi(d_o^4 - d_i^4)/64$ (diametral), $J = 2I$ (polar).

    **Arguments:**

    - `d_outer`, `d_inner`: diameters, m (scalars or arrays of one shape).

    **Returns:**

    `(A, I, J)` in m², m⁴, m⁴.
    """
    do = np.asarray(d_outer, dtype=float)
    di = np.asarray(d_inner, dtype=float)
    A = 0.25 * np.pi * (do**2 - di**2)
    I = np.pi / 64.0 * (do**4 - di**4)
    return A, I, 2.0 * I


def cowper_kappa(nu, d_outer, d_inner):
    """Cowper's κ of a hollow circle (:func:`shear_coefficient` without the checks); plain
    arithmetic, so NumPy and JAX arrays alike (the JAX build, `jaxgear.fe.shaft_jax`, uses it)."""
    m2 = (d_inner / d_outer) ** 2
    a = (1.0 + m2) ** 2
    return 6.0 * (1.0 + nu) * a / ((7.0 + 6.0 * nu) * a + (20.0 + 12.0 * nu) * m2)


def _shape_functions(L, Phi, xp=np):
    """Interpolation rows at the Gauss points, for `ne` elements.

    Returns `N` (ne, nq, 6, 12): displacement/rotation fields ``ux uy uz θx θy θz`` from the
    12 element DOFs, and `B` (ne, nq, 6, 12): generalised strains ``uz', θx', θy', θz',
    γxz, γyz``. `xp` is the array namespace (`numpy` at build time, `jax.numpy` for the
    differentiable build): the entries are assembled without in-place writes, so the one
    formula serves both.
    """
    ne, nq = L.shape[0], _XI.size
    x = xp.asarray(_XI)[None, :]
    Lq = L[:, None]
    c = 1.0 / (1.0 + Phi[:, None])
    P = Phi[:, None]
    # Planar Timoshenko functions for DOFs [w1, θ1, w2, θ2], θ = w' + (shear), ξ = z/L.
    Nw = [c * (2 * x**3 - 3 * x**2 - P * x + 1 + P),
          c * Lq * (x**3 - (2 + P / 2) * x**2 + (1 + P / 2) * x),
          c * (-2 * x**3 + 3 * x**2 + P * x),
          c * Lq * (x**3 - (1 - P / 2) * x**2 - (P / 2) * x)]
    dNw = [c * (6 * x**2 - 6 * x - P) / Lq,
           c * Lq * (3 * x**2 - (4 + P) * x + 1 + P / 2) / Lq,
           c * (-6 * x**2 + 6 * x + P) / Lq,
           c * Lq * (3 * x**2 - (2 - P) * x - P / 2) / Lq]
    Nt = [c * 6 * (x**2 - x) / Lq,
          c * (3 * x**2 - (4 + P) * x + 1 + P),
          -c * 6 * (x**2 - x) / Lq,
          c * (3 * x**2 - (2 - P) * x)]
    dNt = [c * 6 * (2 * x - 1) / Lq / Lq,
           c * (6 * x - 4 - P) / Lq,
           -c * 6 * (2 * x - 1) / Lq / Lq,
           c * (6 * x - 2 + P) / Lq]
    one = xp.ones((ne, nq))
    Na = [one - x, one * x]  # linear, for uz and θz
    dNa = [-one / Lq, one / Lq]
    zero = xp.zeros((ne, nq))
    N = [[zero] * 12 for _ in range(6)]
    B = [[zero] * 12 for _ in range(6)]
    xz = (0, 4, 6, 10)  # ux1 θy1 ux2 θy2: w = ux, θ = θy
    yz = (1, 3, 7, 9)  # uy1 θx1 uy2 θx2: w = uy, θ = -θx
    s = (1.0, -1.0, 1.0, -1.0)
    for k in range(4):
        N[0][xz[k]] = Nw[k]
        N[4][xz[k]] = Nt[k]
        N[1][yz[k]] = Nw[k] * s[k]
        N[3][yz[k]] = -Nt[k] * s[k]
        B[1][yz[k]] = -dNt[k] * s[k]  # θx'
        B[2][xz[k]] = dNt[k]  # θy'
        B[4][xz[k]] = dNw[k] - Nt[k]  # γxz = ux' - θy
        B[5][yz[k]] = (dNw[k] - Nt[k]) * s[k]  # γyz = uy' + θx
    for k, d in enumerate((2, 8)):
        N[2][d] = Na[k]
        B[0][d] = dNa[k]  # uz'
    for k, d in enumerate((5, 11)):
        N[5][d] = Na[k]
        B[3][d] = dNa[k]  # θz'

    def stack(T):
        return xp.stack([xp.stack(row, axis=-1) for row in T], axis=-2)

    return stack(N), stack(B)


def _gyroscopic(N, wq, rhoJ, xp=np):
    Gx = xp.einsum("eq,eqi,eqj->eij", wq * rhoJ[:, None], N[:, :, 3, :], N[:, :, 4, :])
    return Gx - xp.swapaxes(Gx, -1, -2)


def element_matrices_xp(xp, L, E, nu, rho, d_outer, d_inner, kappa):
    """K, M, G of `ne` Timoshenko shaft elements in the array namespace `xp` (no checks).

    The one implementation of the element formulas (:func:`timoshenko_beam`,
    :func:`beam_gyroscopic`): :func:`element_matrices` calls it with NumPy after checking and
    broadcasting its inputs, the differentiable shaft build (`jaxgear.fe.shaft_jax`) with
    `jax.numpy`. `L`, `d_outer`, `d_inner`, `kappa` are `(ne,)` arrays of `xp`; `E`, `nu`,
    `rho` scalars or `(ne,)` arrays.
    """
    A = 0.25 * xp.pi * (d_outer**2 - d_inner**2)
    I = xp.pi / 64.0 * (d_outer**4 - d_inner**4)
    J = 2.0 * I
    Gm = E / (2.0 * (1.0 + nu))
    Phi = 12.0 * E * I / (kappa * Gm * A * L**2)
    N, B = _shape_functions(L, Phi, xp)
    D = xp.stack([E * A, E * I, E * I, Gm * J, kappa * Gm * A, kappa * Gm * A], axis=-1)
    mu = xp.stack([rho * A, rho * A, rho * A, rho * I, rho * I, rho * J], axis=-1)
    wq = xp.asarray(_WQ)[None, :] * L[:, None]  # (ne, nq) quadrature weights in z
    K = xp.einsum("eq,eqai,ea,eqaj->eij", wq, B, D, B)
    M = xp.einsum("eq,eqai,ea,eqaj->eij", wq, N, mu, N)
    G = _gyroscopic(N, wq, rho * J, xp)
    K = 0.5 * (K + xp.swapaxes(K, -1, -2))
    M = 0.5 * (M + xp.swapaxes(M, -1, -2))
    return K, M, G


def element_matrices(L, E, nu, rho, d_outer, d_inner, kappa):
    """Vectorised K, M, G (per unit spin) of `ne` Timoshenko shaft elements (12×12 each).

    **Arguments:** element length `L` (m), `E` (Pa), `nu`, `rho` (kg/m³), `d_outer`,
    `d_inner` (m), shear coefficient `kappa`: arrays of shape `(ne,)` (or broadcastable).

    **Returns:** `(K, M, G)`, each of shape `(ne, 12, 12)` (see :func:`timoshenko_beam`).
    """
    L, E, nu, rho, do, di, kappa = (
        np.asarray(v, dtype=float)
        for v in np.broadcast_arrays(L, E, nu, rho, d_outer, d_inner, kappa)
    )
    return element_matrices_xp(np, L, E, nu, rho, do, di, kappa)


def _validate(length, E, nu, rho, d_outer, d_inner, kappa):
    _check_positive("length", length)
    _check_positive("E", E)
    _check_positive("rho", rho, allow_zero=True)
    _check_section(nu, d_outer, d_inner)
    if kappa is not None:
        _check_positive("kappa", kappa)


def timoshenko_beam(
    length: Real,
    E: Real,
    nu: Real,
    rho: Real,
    d_outer: Real,
    d_inner: Real = 0.0,
    kappa: Real | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of a 3D Timoshenko beam element along local z (docs/shafts.md#timoshenko-beam-element).

    $$K = \\int_0^L B^\\mathsf{T} \\operatorname{diag}(EA, EI, EI, GJ, \\kappa GA, \\kappa GA)\\, B\\, dz,
    \\qquad
    M = \\int_0^L N^\\mathsf{T} \\operatorname{diag}(\\rho A, \\rho A, \\rho A, \\rho I, \\rho I, \\rho J)\\, N\\, dz$$

    with the Timoshenko interpolation $N$ of this module's docstring,
    $\\Phi = 12EI/(\\kappa G A L^2)$, $G = E/(2(1+\\nu))$; the bending blocks equal the classic
    $\\frac{EI}{(1+\\Phi)L^3}[12, 6L, -12, 6L; \\ldots, (4+\\Phi)L^2, \\ldots, (2-\\Phi)L^2]$.

    **Arguments:**

    - `length`: element length L, m (> 0).
    - `E`: Young's modulus, Pa (> 0).
    - `nu`: Poisson's ratio, in (-1, 0.5).
    - `rho`: density, kg/m³ (≥ 0).
    - `d_outer`, `d_inner`: section diameters, m (0 ≤ d_inner < d_outer).
    - `kappa`: shear coefficient; `None` for Cowper's value (`shear_coefficient`).

    **Returns:**

    `(K, M)`, each of shape `(12, 12)`: N/m, N/rad, N·m/rad blocks and kg, kg·m, kg·m² blocks,
    DOFs `[ux uy uz θx θy θz]` of node 1 then node 2.
    """
    _validate(length, E, nu, rho, d_outer, d_inner, kappa)
    if kappa is None:
        kappa = shear_coefficient(nu, d_outer, d_inner)
    K, M, _ = element_matrices([length], [E], [nu], [rho], [d_outer], [d_inner], [kappa])
    return K[0], M[0]


def beam_gyroscopic(
    length: Real,
    rho: Real,
    d_outer: Real,
    d_inner: Real = 0.0,
    *,
    E: Real | None = None,
    nu: Real | None = None,
    kappa: Real | None = None,
) -> np.ndarray:
    """Gyroscopic matrix of a 3D Timoshenko beam element per unit spin about +z (docs/shafts.md#timoshenko-beam-element).

    $$G = \\rho J \\int_0^L \\left(N_{\\theta x}^\\mathsf{T} N_{\\theta y}
    - N_{\\theta y}^\\mathsf{T} N_{\\theta x}\\right) dz,$$

    used as $M\\ddot q + \\Omega G \\dot q + K q = F$; a rigid tilt rate $\\dot\\theta_y = w$ of
    the element needs the moment $M_x = \\rho J L\\, \\Omega w$ (project convention
    $G[\\theta_x, \\theta_y] = +I_p$).

    **Arguments:**

    - `length`: element length, m (> 0).
    - `rho`: density, kg/m³ (≥ 0).
    - `d_outer`, `d_inner`: section diameters, m.
    - `E`, `nu`: Young's modulus (Pa) and Poisson's ratio; they set the shear parameter Φ of
      the interpolation, so give them to match `timoshenko_beam`. With both `None`, Φ = 0
      (Euler–Bernoulli/Rayleigh interpolation).
    - `kappa`: shear coefficient; `None` for Cowper's value.

    **Returns:**

    `G`, shape `(12, 12)`, skew-symmetric, kg·m² (per rad/s of spin).
    """
    if (E is None) != (nu is None):
        raise ValueError(f"beam_gyroscopic: give both E and nu or neither (got E={E!r}, nu={nu!r})")
    if E is None:
        _validate(length, 1.0, 0.3, rho, d_outer, d_inner, kappa)
        L = np.array([float(length)])
        N, _ = _shape_functions(L, np.zeros(1))
        _, _, J = section_properties(d_outer, d_inner)
        return _gyroscopic(N, _WQ[None, :] * L[:, None], np.array([rho * J]))[0]
    _validate(length, E, nu, rho, d_outer, d_inner, kappa)
    if kappa is None:
        kappa = shear_coefficient(nu, d_outer, d_inner)
    _, _, G = element_matrices([length], [E], [nu], [rho], [d_outer], [d_inner], [kappa])
    return G[0]


_element_matrices = element_matrices  # the earlier (private) name, for code written against it
