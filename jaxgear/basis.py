"""The Ritz basis of the reduced model: the lowest modes of the linearised gearbox plus a
static correction per mesh (docs/solver.md). Used by :func:`jaxgear.build` and by the
rebuilt bases of :func:`jaxgear.rolling.loaded_model` and the geometry module; runs once,
outside jit (NumPy/SciPy).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ._fields import CaseError
from .gearbox import Gearbox

__all__ = ["mesh_flexibility_captured", "ritz_basis", "ritz_selection"]


def _linear_system(model: Gearbox):
    M = np.array(model.mass_matrix())
    K = np.array(model.stiffness_matrix())
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        md = np.asarray(dofs)
        K[np.ix_(md, md)] += np.asarray(el.mesh.linearised_stiffness(0.0))
    return 0.5 * (K + K.T), 0.5 * (M + M.T)


def _mesh_vectors(model: Gearbox, n: int) -> list[np.ndarray]:
    """Each mesh's projection vector V in full coordinates, (n,) each."""
    out = []
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        V = np.zeros(n)
        V[np.asarray(dofs)] = np.asarray(el.mesh.projection(0.0))
        out.append(V)
    return out


def ritz_basis(
    model: Gearbox, cutoff_hz: float, *, mesh_energy: float = 0.02, max_factor: float = 4.0
) -> tuple[np.ndarray, np.ndarray]:
    """Mass-normalised undamped modes of the linear system with the mean mesh stiffness.

    Keeps every mode below `cutoff_hz` (at least 6), and also every mode up to
    `max_factor × cutoff_hz` that stores at least `mesh_energy` of its strain energy in a
    mesh spring (`k̄ (Vᵀφ)² / ω²`, the largest over the meshes): the mesh modes carry the
    dynamic transmission error and must not be cut off even for small, stiff gearboxes (the
    rig's mesh mode is near 9 kHz). Then adds one static mesh correction vector per mesh (see
    the code). Returns `(Φ, ω)`, Φ of shape (n, m), mass-normalised, ω ascending.
    """
    Phi, w, _, _ = _ritz(model, cutoff_hz, mesh_energy, max_factor)
    return Phi, w


def ritz_selection(
    model: Gearbox, cutoff_hz: float, *, mesh_energy: float = 0.02, max_factor: float = 4.0
) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """Which modes :func:`ritz_basis` keeps (indices in ascending frequency) and, per mesh,
    whether it added that mesh's static correction vector: the selection that a differentiable
    rebuild of the basis (`jaxgear.geometry.ritz_basis_jax`) holds fixed."""
    _, _, keep, corr = _ritz(model, cutoff_hz, mesh_energy, max_factor)
    return tuple(int(i) for i in np.flatnonzero(keep)), tuple(corr)


def _ritz(model: Gearbox, cutoff_hz: float, mesh_energy: float, max_factor: float):
    K, M = _linear_system(model)
    lam, vec = scipy.linalg.eigh(K, M)
    if lam[0] <= 0:
        raise CaseError(
            f"build: the assembled linear system is not positive definite (lowest eigenvalue "
            f"{lam[0]:.3e}); check that every shaft is held by bearings and the casing is fixed"
        )
    w = np.sqrt(lam)
    f = w / (2 * np.pi)
    frac = _mesh_energy_fraction(model, vec, w)
    keep = (f <= cutoff_hz) | ((frac >= mesh_energy) & (f <= max_factor * cutoff_hz))
    keep[:6] = True
    Phi = vec[:, keep]
    # Static mesh correction (modal truncation augmentation): per mesh, add the static shape
    # of a unit mesh force, ψ = K⁻¹V, M-orthogonalised against the kept modes (and the
    # corrections of the meshes before it), and re-diagonalise, so that the basis holds the
    # full quasi-static compliance of every mesh (Vᵀ K⁻¹ V) whatever the cut-off. Each adds
    # one Ritz vector near its residual mesh frequency.
    B = Phi
    corr = []
    for Vf in _mesh_vectors(model, K.shape[0]):
        psi = np.linalg.solve(K, Vf)
        psi = psi - B @ (B.T @ (M @ psi))
        nrm = np.sqrt(psi @ M @ psi)
        corr.append(bool(nrm > 1e-12 * np.sqrt((np.linalg.solve(K, Vf)) @ M
                                               @ np.linalg.solve(K, Vf))))
        if corr[-1]:
            B = np.concatenate([B, (psi / nrm)[:, None]], axis=1)
    if B.shape[1] > Phi.shape[1]:
        lam_r, X = scipy.linalg.eigh(B.T @ K @ B, B.T @ M @ B)
        Phi, w_keep = B @ X, np.sqrt(lam_r)
    else:
        w_keep = w[keep]
    return Phi, w_keep, keep, corr


def _mesh_energy_fraction(model: Gearbox, vec: np.ndarray, w: np.ndarray) -> np.ndarray:
    frac = None
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        md = np.asarray(dofs)
        V = np.asarray(el.mesh.projection(0.0))
        kbar = float(el.mesh.stiffness.mean(0.0))
        f = kbar * (V @ vec[md, :]) ** 2 / w**2
        frac = f if frac is None else np.maximum(frac, f)
    return frac


def mesh_flexibility_captured(model: Gearbox) -> float:
    """Fraction of the static mesh-direction flexibility `Vᵀ K⁻¹ V` that the basis represents.

    `Σ_kept (Vᵀφ_i)²/ω_i²` over `Vᵀ K⁻¹ V` (K with the mean mesh stiffness); 1 means the
    quasi-static mesh compliance is fully in the basis. For a gear train: the least over its
    meshes.
    """
    K, _ = _linear_system(model)
    Phi = np.asarray(model.basis)
    w = np.asarray(model.basis_omega)
    out = []
    for V in _mesh_vectors(model, K.shape[0]):
        full = V @ np.linalg.solve(K, V)
        out.append(float(np.sum((V @ Phi) ** 2 / w**2) / full))
    return min(out)


# ---------------------------------------------------------------------- the build
