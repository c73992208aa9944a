"""Reduction of a grounded solid to its distributing condensation nodes (build time).

Static condensation onto RBE3 nodes, `K* = (W K⁻¹ Wᵀ)⁻¹`, consistent mass and body-load
influence, and optional Craig–Bampton fixed-interface modes (docs/casing.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from .checks import RealVector
from .condense import rigid_body_vectors
from .coupling import Coupling, coupling_matrix
from .solid import SolidModel

__all__ = ["Condensed", "condense_grounded"]


class Condensed(NamedTuple):
    """Result of :func:`condense_grounded` (NumPy arrays; `n = 6 n_c + n_modes`).

    - `K`, `M`: condensed stiffness and mass, shape `(n, n)`.
    - `L`: condensed body-load influence `Tᵀ M R_full`, shape `(n, 6)`.
    - `T`: full displacement per unit condensed coordinate, shape `(3N, n)` (rows of fixed
      DOFs are zero); for the node DOFs these are the static shapes, then the modes.
    - `W`: stacked coupling matrix, ``scipy.sparse`` CSR, shape `(6 n_c, 3N)`.
    - `free`: free (not fixed) DOF indices, shape `(n_free,)`.
    - `freqs_hz`: fixed-interface natural frequencies of the appended modes, Hz.
    """

    K: np.ndarray
    M: np.ndarray
    L: np.ndarray
    T: np.ndarray
    W: scipy.sparse.csr_matrix
    free: np.ndarray
    freqs_hz: np.ndarray


def condense_grounded(
    model: SolidModel,
    couplings: Sequence[Coupling],
    fixed_points: RealVector,
    *,
    n_modes: int = 0,
) -> Condensed:
    """Condense a grounded solid onto distributing (RBE3-like) condensation nodes.

    With the fixed points removed (their displacement is zero relative to the base), let `K`
    be the free-DOF stiffness and `W` the stacked coupling matrix (`q = W u`, shape
    `6 n_c × n_free`, docs/casing.md). The static displacement field for prescribed node
    motion `q`, with no other load, minimises `½ uᵀ K u` subject to `W u = q`:

    $$K u = W^\\mathsf{T}\\lambda,\\ W u = q \\;\\Rightarrow\\;
    \\lambda = (W K^{-1} W^\\mathsf{T})^{-1} q = K^* q,\\quad
    u = T q,\\ T = K^{-1} W^\\mathsf{T} K^*.$$

    So the condensed stiffness is the inverse of the condensed flexibility,
    $K^* = (W K^{-1} W^\\mathsf{T})^{-1} = T^\\mathsf{T} K T$ (since `W T = I`), the node
    forces `λ` are distributed on the FE points as `Wᵀ λ` (the RBE3 load distribution, so the
    coupling adds no stiffness), and

    $$M^* = T^\\mathsf{T} M T, \\qquad L = T^\\mathsf{T} (M R_\\text{full})_\\text{free}$$

    where `R_full` holds the rigid-body vectors of all FE points about the body origin
    (columns: unit translations x, y, z, unit rotations about x, y, z). The casing is
    described relative to the base, which carries the feet, so a base acceleration `a` loads
    every point with `-(M R_full a)` (the consistent-mass rows of the free DOFs include the
    coupling to the moving feet); condensed, `-L a`. For a static load `f` anywhere on the
    casing the condensed problem `K* q = Tᵀ f` gives `q = W K⁻¹ f`, the exact node motion of
    the full model (the Guyan exactness of docs/casing.md). For a grounded casing
    `R*ᵀ L ≠` the rigid-body mass: the feet carry the rest of the inertial load.

    `K` is factorised once (SuperLU, symmetric mode, minimum-degree ordering of `K + Kᵀ`) and
    solved for the `6 n_c` right-hand sides `Wᵀ`.

    Craig–Bampton (`n_modes > 0`): the lowest fixed-interface modes — the casing with its
    condensation nodes held, `K φ = ω² M φ` subject to `W φ = 0` — are appended,
    mass-normalised; with `S = K⁻¹ - T W K⁻¹` (the constrained flexibility) they are the
    dominant eigenvectors of `S M` (shift-invert Lanczos). Then `Tᵀ K Φ = K* W Φ = 0`, so the
    condensed stiffness is `blockdiag(K*, diag ω²)`, `M = [T Φ]ᵀ M [T Φ]` (modal block `I`),
    `L = [T Φ]ᵀ M R_full`.

    **Arguments:**

    - `model`: the assembled :class:`jaxgear.fe.solid.SolidModel`.
    - `couplings`: the condensation nodes, in order.
    - `fixed_points`: FE point indices held fixed (all three components).
    - `n_modes`: number of fixed-interface modes (≥ 0).

    **Returns:** a :class:`Condensed`.
    """
    n_modes = int(n_modes)
    if n_modes < 0:
        raise ValueError(f"n_modes={n_modes!r} must be a non-negative integer")
    fixed_points = np.unique(np.asarray(fixed_points, dtype=np.int64))
    if fixed_points.size == 0:
        raise ValueError("fixed_points is empty: a grounded casing needs fixed (foot) points")
    n = 3 * model.points.shape[0]
    is_fixed = np.zeros(n, dtype=bool)
    is_fixed[(3 * fixed_points[:, None] + np.arange(3)).ravel()] = True
    free = np.flatnonzero(~is_fixed)
    W = coupling_matrix(model, couplings)
    Kff = model.K[free][:, free].tocsc()
    Mf = model.M[free]
    Mff = Mf[:, free].tocsr()
    Wf = W[:, free]
    lu = scipy.sparse.linalg.splu(
        Kff,
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    X = lu.solve(np.ascontiguousarray(Wf.T.toarray()))  # K⁻¹ Wᵀ
    F = np.asarray(Wf @ X)
    F = 0.5 * (F + F.T)
    try:
        cf = scipy.linalg.cho_factor(F)
    except np.linalg.LinAlgError:
        raise ValueError(
            "the condensed flexibility W K⁻¹ Wᵀ is singular: two condensation nodes couple "
            "the same points, or a coupling is not held by the fixed points"
        ) from None
    Ks = scipy.linalg.cho_solve(cf, np.eye(F.shape[0]))
    Ks = 0.5 * (Ks + Ks.T)
    Tf = X @ Ks
    R = rigid_body_vectors(model.points)  # (6N, 6) for 6-DOF nodes; keep translations
    R = R.reshape(-1, 6, 6)[:, :3, :].reshape(n, 6)
    MR = np.asarray(Mf @ R)  # free rows of M_full R_full
    freqs = np.zeros(0)
    if n_modes:
        Phi, lam = _fixed_interface_modes(lu, Tf, Wf, Mff, n_modes)
        freqs = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi)
        basis = np.hstack([Tf, Phi])
        Kc = scipy.linalg.block_diag(Ks, np.diag(lam))
    else:
        basis = Tf
        Kc = Ks
    Mc = basis.T @ (Mff @ basis)
    Mc = 0.5 * (Mc + Mc.T)
    if n_modes:
        Mc[6 * len(couplings) :, 6 * len(couplings) :] = np.eye(n_modes)
    Lc = basis.T @ MR
    T = np.zeros((n, basis.shape[1]))
    T[free] = basis
    return Condensed(Kc, Mc, Lc, T, W, free, freqs)


def _fixed_interface_modes(lu, Tf, Wf, Mff, n_modes):
    """Lowest modes of K φ = ω² M φ with W φ = 0 (shift-invert on the constrained flexibility)."""
    nf = Tf.shape[0]
    if n_modes > nf - Wf.shape[0] - 2:
        raise ValueError(f"n_modes={n_modes} is too large for {nf} free DOFs")

    def S(f):
        f = np.asarray(f).reshape(nf, -1)
        y = lu.solve(np.ascontiguousarray(f))
        return (y - Tf @ (Wf @ y)).reshape(np.shape(f))

    op = scipy.sparse.linalg.LinearOperator((nf, nf), matvec=S, dtype=float)
    rng = np.random.default_rng(0)
    v0 = S(rng.standard_normal(nf))[:, 0]
    # Mode 3 (shift-invert) of ARPACK only applies OPinv·M; the first argument (normally the
    # stiffness) is not used, the constrained stiffness never being formed.
    lam, phi = scipy.sparse.linalg.eigsh(
        Mff, k=n_modes, M=Mff, sigma=0.0, which="LM", OPinv=op, v0=v0
    )
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    phi = phi - Tf @ (Wf @ phi)  # remove round-off out of the constraint W φ = 0
    nrm = np.sqrt(np.einsum("ik,ik->k", phi, Mff @ phi))
    return phi / nrm, lam
