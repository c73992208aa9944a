"""Condensation of linear FE models: Guyan, Craig–Bampton and RBE3-like coupling (build time).

Everything here is NumPy/SciPy and runs once, at build time (docs/shafts.md#guyan-condensation). DOFs are
node-major with 6 DOF per node in the order ``ux, uy, uz, θx, θy, θz`` (DOF ``6*i + j`` is
DOF ``j`` of node ``i``) wherever nodes are involved.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from .. import substructure
from .beam import ArrayIn, Real

__all__ = [
    "craig_bampton",
    "guyan",
    "rbe3_coupling",
    "rbe3_weights",
    "reduce_matrices",
    "rigid_body_vectors",
]

# Above this many slave DOFs the fixed-interface eigenproblem is solved with sparse
# shift-invert Lanczos instead of a dense generalised eigensolver.
_DENSE_EIG_MAX = 2500


def _check_square(name: str, A) -> int:
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{name} must be a square matrix, got shape {A.shape}")
    return A.shape[0]


def _master_slave(n: int, masters: ArrayIn) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(masters)
    if m.ndim != 1:
        raise ValueError(f"masters must be a 1-D sequence of DOF indices, got shape {m.shape}")
    if m.size == 0:
        raise ValueError("masters is empty: at least one master DOF is needed")
    if not np.issubdtype(m.dtype, np.integer):
        if not np.all(m == np.round(m)):
            raise ValueError(f"masters must be integer DOF indices, got {m!r}")
        m = m.astype(np.int64)
    bad = m[(m < 0) | (m >= n)]
    if bad.size:
        raise ValueError(f"masters: DOF index {int(bad[0])} is outside 0..{n - 1}")
    uniq, counts = np.unique(m, return_counts=True)
    if np.any(counts > 1):
        raise ValueError(f"masters: DOF index {int(uniq[counts > 1][0])} is listed twice")
    is_slave = np.ones(n, dtype=bool)
    is_slave[m] = False
    return m.astype(np.int64), np.flatnonzero(is_slave)


def _slave_solve(K, m: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Return ``K_ss⁻¹ K_sm``; sparse LU for sparse K, Cholesky (or LU) for dense K."""
    if scipy.sparse.issparse(K):
        Kc = scipy.sparse.csc_array(K)
        Kss = Kc[s][:, s].tocsc()
        Ksm = Kc[s][:, m].toarray()
        try:
            lu = scipy.sparse.linalg.splu(Kss)
        except RuntimeError as err:
            raise ValueError(
                f"K_ss (slave-slave stiffness, {s.size} DOFs) is singular: the slaves are not "
                f"held by the masters ({err})"
            ) from None
        X = lu.solve(Ksm)
    else:
        Kss = K[np.ix_(s, s)]
        Ksm = K[np.ix_(s, m)]
        try:
            cf = scipy.linalg.cho_factor(Kss)
            X = scipy.linalg.cho_solve(cf, Ksm)
        except np.linalg.LinAlgError:
            try:
                X = scipy.linalg.solve(Kss, Ksm)
            except np.linalg.LinAlgError:
                raise ValueError(
                    f"K_ss (slave-slave stiffness, {s.size} DOFs) is singular: the slaves "
                    "are not held by the masters"
                ) from None
    if not np.all(np.isfinite(X)):
        raise ValueError(
            f"K_ss (slave-slave stiffness, {s.size} DOFs) is singular: the slaves are not held "
            "by the masters"
        )
    return X


def guyan(K, masters: ArrayIn) -> np.ndarray:
    """Guyan (static) condensation basis (docs/shafts.md#guyan-condensation).

    Static equilibrium of the unloaded slaves gives

    $$X_s = -K_{ss}^{-1} K_{sm} X_m, \\qquad X = T X_m, \\qquad T = [I;\\ -K_{ss}^{-1}K_{sm}]$$

    with the rows of `T` in the original DOF order (rows of the masters are the identity, in
    the order given). Reduced matrices are `Tᵀ A T` (see `reduce_matrices`), reduced loads
    `Tᵀ F`. The master displacements of the condensed static problem `Tᵀ K T X_m = Tᵀ F` equal
    the full model's for any static load `F` (exact, not an approximation).

    **Arguments:**

    - `K`: stiffness, shape `(n, n)`, dense NumPy or `scipy.sparse` (a sparse LU of `K_ss` is
      used for sparse input). `K_ss` must be non-singular (the masters hold the structure).
    - `masters`: master DOF indices, shape `(n_m,)`, distinct, in the order wanted.

    **Returns:**

    `T`, dense, shape `(n, n_m)`, dimensionless.
    """
    n = _check_square("K", K)
    m, s = _master_slave(n, masters)
    T = np.zeros((n, m.size))
    T[m, np.arange(m.size)] = 1.0
    if s.size:
        T[s] = -_slave_solve(K, m, s)
    return T


def craig_bampton(
    K,
    M,
    masters: ArrayIn,
    *,
    n_modes: int | None = None,
    f_cut: Real | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Craig–Bampton basis: Guyan constraint modes plus fixed-interface modes (docs/shafts.md#guyan-condensation).

    $$X = [\\Psi\\ \\ \\Phi] \\begin{bmatrix} X_m \\\\ \\eta \\end{bmatrix}, \\qquad
    \\Psi = T_\\text{Guyan}, \\qquad
    \\Phi = \\begin{bmatrix} 0 \\\\ \\phi \\end{bmatrix},\\ K_{ss}\\phi = \\omega^2 M_{ss}\\phi,\\
    \\phi^\\mathsf{T} M_{ss}\\phi = I$$

    The fixed-interface modes are mass-normalised, so `Tᵀ K T` is block diagonal with
    `diag(ω²)` in the modal block. Modes are kept by count (`n_modes`) or by cut-off
    (all modes with `f = ω / 2π ≤ f_cut`); give exactly one of the two.

    **Arguments:**

    - `K`, `M`: stiffness and mass, shape `(n, n)`, dense or `scipy.sparse`, symmetric,
      `K_ss` positive definite and `M_ss` positive definite.
    - `masters`: master DOF indices, shape `(n_m,)`.
    - `n_modes`: number of fixed-interface modes (≥ 0).
    - `f_cut`: cut-off frequency, Hz (> 0).

    **Returns:**

    `(T, freqs_hz)`: `T` of shape `(n, n_m + n_k)` (masters first, then modes in ascending
    frequency) and the fixed-interface natural frequencies, Hz, shape `(n_k,)`.
    """
    if (n_modes is None) == (f_cut is None):
        raise ValueError(
            f"craig_bampton: give exactly one of n_modes or f_cut (got n_modes={n_modes!r}, "
            f"f_cut={f_cut!r})"
        )
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 0):
        raise ValueError(f"craig_bampton: n_modes={n_modes!r} must be a non-negative integer")
    if f_cut is not None and not (np.isfinite(f_cut) and f_cut > 0):
        raise ValueError(f"craig_bampton: f_cut={f_cut!r} Hz must be a positive number")
    n = _check_square("K", K)
    if _check_square("M", M) != n:
        raise ValueError(f"M has shape {M.shape} but K has shape {K.shape}")
    Tg = guyan(K, masters)
    _, s = _master_slave(n, masters)
    if n_modes is not None and n_modes > s.size:
        raise ValueError(f"craig_bampton: n_modes={n_modes} exceeds the {s.size} slave DOFs")
    if s.size == 0 or n_modes == 0:
        return Tg, np.zeros(0)

    sparse = scipy.sparse.issparse(K) or scipy.sparse.issparse(M)
    if sparse:
        Kc, Mc = scipy.sparse.csr_array(K), scipy.sparse.csr_array(M)
        Kss, Mss = Kc[s][:, s], Mc[s][:, s]
    else:
        Kss, Mss = K[np.ix_(s, s)], M[np.ix_(s, s)]

    if s.size <= _DENSE_EIG_MAX:
        Kd = Kss.toarray() if sparse else Kss
        Md = Mss.toarray() if sparse else Mss
        if n_modes is not None:
            lam, phi = scipy.linalg.eigh(Kd, Md, subset_by_index=(0, n_modes - 1))
        else:
            w_cut2 = (2.0 * np.pi * f_cut) ** 2
            lam, phi = scipy.linalg.eigh(Kd, Md, subset_by_value=(-np.inf, w_cut2))
    else:
        Kss_c, Mss_c = scipy.sparse.csc_array(Kss), scipy.sparse.csc_array(Mss)
        k = n_modes if n_modes is not None else 20
        while True:
            k = min(k, s.size - 2)
            lam, phi = scipy.sparse.linalg.eigsh(Kss_c, k=k, M=Mss_c, sigma=0.0, which="LM")
            order = np.argsort(lam)
            lam, phi = lam[order], phi[:, order]
            if n_modes is not None:
                break
            w_cut2 = (2.0 * np.pi * f_cut) ** 2
            if lam[-1] > w_cut2 or k >= s.size - 2:
                keep = lam <= w_cut2
                lam, phi = lam[keep], phi[:, keep]
                break
            k *= 2
        # eigsh normalises to M-orthonormal already; re-normalise against round-off.
        nrm = np.sqrt(np.einsum("ik,ik->k", phi, Mss_c @ phi))
        phi = phi / nrm
    lam = np.maximum(lam, 0.0)
    Phi = np.zeros((n, lam.size))
    Phi[s] = phi
    return np.hstack([Tg, Phi]), np.sqrt(lam) / (2.0 * np.pi)


def reduce_matrices(T: np.ndarray, *mats) -> tuple[np.ndarray, ...]:
    """Project matrices onto a reduction basis: $A^* = T^\\mathsf{T} A T$ (docs/shafts.md#guyan-condensation).

    **Arguments:**

    - `T`: basis, shape `(n, r)`.
    - `*mats`: matrices of shape `(n, n)`, dense or `scipy.sparse`.

    **Returns:**

    A tuple of dense arrays of shape `(r, r)`, one per matrix; symmetric inputs give exactly
    symmetric outputs and skew-symmetric inputs exactly skew-symmetric outputs.
    """
    T = np.asarray(T)
    out = []
    for i, A in enumerate(mats):
        if A.shape != (T.shape[0], T.shape[0]):
            raise ValueError(
                f"reduce_matrices: matrix {i} has shape {A.shape}, expected "
                f"({T.shape[0]}, {T.shape[0]}) to match T of shape {T.shape}"
            )
        R = np.asarray(T.T @ (A @ T))
        if scipy.sparse.issparse(A):
            sym = abs(A - A.T).max()
            skew = abs(A + A.T).max()
            scale = abs(A).max()
        else:
            sym = np.max(np.abs(A - A.T))
            skew = np.max(np.abs(A + A.T))
            scale = np.max(np.abs(A))
        if sym <= 1e-12 * scale:
            R = 0.5 * (R + R.T)
        elif skew <= 1e-12 * scale:
            R = 0.5 * (R - R.T)
        out.append(R)
    return tuple(out)


def rigid_body_vectors(positions: ArrayIn) -> np.ndarray:
    """Rigid-body motion vectors of 6-DOF nodes about the origin, as a NumPy array.

    The build-time form of :func:`jaxgear.substructure.rigid_body_vectors` (the one
    definition; see there).

    **Arguments:**

    - `positions`: node positions, m, shape `(n_nodes, 3)`.

    **Returns:** `R`, shape `(6 n_nodes, 6)`.
    """
    return np.asarray(substructure.rigid_body_vectors(np.asarray(positions, dtype=float)))


def rbe3_weights(node_coords: ArrayIn, weights: ArrayIn | None = None) -> np.ndarray:
    """Normalised RBE3 weights $w_i / \\sum_j w_j$ (docs/shafts.md#condensation-nodes).

    **Arguments:**

    - `node_coords`: coupled node positions, m, shape `(k, 3)` (only `k` is used).
    - `weights`: non-negative weights, shape `(k,)`, not all zero; `None` for equal weights.

    **Returns:**

    Weights summing to one, shape `(k,)`.
    """
    x = np.asarray(node_coords, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0:
        raise ValueError(f"node_coords must have shape (k, 3) with k ≥ 1, got {x.shape}")
    k = x.shape[0]
    if weights is None:
        return np.full(k, 1.0 / k)
    w = np.asarray(weights, dtype=float)
    if w.shape != (k,):
        raise ValueError(f"weights has shape {w.shape}, expected ({k},) to match node_coords")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        i = int(np.flatnonzero(~np.isfinite(w) | (w < 0))[0])
        raise ValueError(f"weights[{i}]={float(w[i])!r} must be finite and non-negative")
    total = w.sum()
    if total <= 0:
        raise ValueError("weights sum to zero: at least one coupled node needs a positive weight")
    return w / total


def rbe3_coupling(
    ref_point: ArrayIn, node_coords: ArrayIn, weights: ArrayIn | None = None
) -> np.ndarray:
    """Distributing (RBE3-like) coupling of a reference node to translational nodes (docs/shafts.md#condensation-nodes).

    With normalised weights $w_i$ ($\\sum w_i = 1$), weighted centroid
    $\\bar x = \\sum w_i x_i$ and $r_i = x_i - \\bar x$, the reference motion is the weighted
    least-squares rigid fit $u_i \\approx \\bar u + \\theta \\times r_i$ of the coupled
    translations:

    $$\\bar u = \\sum_i w_i u_i, \\qquad
    \\theta = A^{-1} \\sum_i w_i\\, r_i \\times u_i, \\qquad
    A = \\sum_i w_i (|r_i|^2 I - r_i r_i^\\mathsf{T}),$$

    $$u_\\text{ref} = \\bar u + \\theta \\times (x_\\text{ref} - \\bar x), \\qquad
    \\theta_\\text{ref} = \\theta.$$

    When the reference point is the weighted centroid (a bore centre with a symmetric ring of
    nodes) its translation is the weighted mean of docs/shafts.md#condensation-nodes; the offset term makes any
    rigid motion of the coupled nodes move the reference node rigidly with them. The coupling
    is an interpolation: it adds no stiffness.

    **Arguments:**

    - `ref_point`: reference (condensation) node position, m, shape `(3,)`.
    - `node_coords`: coupled node positions, m, shape `(k, 3)`; not all on one line.
    - `weights`: non-negative weights, shape `(k,)`, normalised internally; `None` = equal.

    **Returns:**

    `W`, shape `(6, 3k)`, with `u_ref = W @ u_nodes.ravel()` where `u_nodes` has shape
    `(k, 3)` (node-major `ux, uy, uz`) and `u_ref = [ux, uy, uz, θx, θy, θz]`.
    """
    x_ref = np.asarray(ref_point, dtype=float)
    if x_ref.shape != (3,):
        raise ValueError(f"ref_point must have shape (3,), got {x_ref.shape}")
    x = np.asarray(node_coords, dtype=float)
    w = rbe3_weights(x, weights)
    k = x.shape[0]
    xbar = w @ x
    r = x - xbar
    A = np.einsum("i,ij,ij->", w, r, r) * np.eye(3) - np.einsum("i,ij,ik->jk", w, r, r)
    eig = np.linalg.eigvalsh(A)
    scale = max(np.einsum("i,ij,ij->", w, r, r), 1e-300)
    if eig[0] <= 1e-10 * scale:
        raise ValueError(
            f"rbe3_coupling: the {k} coupled nodes (with positive weight) lie on one line, so "
            "the reference rotations are undetermined; couple at least three non-collinear nodes"
        )
    # θ = A⁻¹ Σ w_i [r_i]× u_i ; [r]× u = r × u.
    cross = np.zeros((k, 3, 3))
    cross[:, 0, 1], cross[:, 0, 2] = -r[:, 2], r[:, 1]
    cross[:, 1, 0], cross[:, 1, 2] = r[:, 2], -r[:, 0]
    cross[:, 2, 0], cross[:, 2, 1] = -r[:, 1], r[:, 0]
    W_rot = np.linalg.solve(A, (w[:, None, None] * cross).transpose(1, 0, 2).reshape(3, 3 * k))
    W_tr = np.kron(w[None, :], np.eye(3))
    d = x_ref - xbar
    # θ × d = -[d]× θ
    dx = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
    W = np.empty((6, 3 * k))
    W[0:3] = W_tr - dx @ W_rot
    W[3:6] = W_rot
    return W
