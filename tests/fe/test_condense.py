"""Guyan, Craig–Bampton, rigid-body vectors and RBE3 coupling (docs/shafts.md#guyan-condensation)."""

import numpy as np
import pytest
import scipy.linalg

from jaxgear.fe import condense
from jaxgear.fe.condense import (
    craig_bampton,
    guyan,
    rbe3_coupling,
    rbe3_weights,
    reduce_matrices,
    rigid_body_vectors,
)
from jaxgear.fe.shaft import condense_shaft, shaft_fe

E, NU, RHO = 2.1e11, 0.3, 7850.0
SEGS = [(0.05, 0.04, 0.0), (0.15, 0.07, 0.03), (0.2, 0.035, 0.0), (0.05, 0.03, 0.0)]  # 0.45 m


def _fe(required_z=(), h=0.01):
    return shaft_fe(SEGS, E, NU, RHO, required_z=required_z, max_element_length=h)


def _node_dofs(idx):
    return (6 * np.asarray(idx)[:, None] + np.arange(6)[None, :]).ravel()


def _hz(K, M):
    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    return np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * np.pi)


# ---------------------------------------------------------------- Guyan


@pytest.mark.parametrize("sparse", [True, False])
def test_guyan_exact_for_static_loads_at_masters(sparse):
    fe = _fe(required_z=[0.1, 0.3])
    K = fe.K if sparse else fe.K.toarray()
    # ground node 0 fully so K is non-singular; masters: three nodes + two single DOFs
    keep = np.arange(6, fe.n_dof)
    Kg = K[keep][:, keep] if sparse else K[np.ix_(keep, keep)]
    j1, j2 = fe.node_index(0.1) - 1, fe.node_index(0.3) - 1
    masters = np.concatenate([_node_dofs([fe.n_nodes - 2, j1, j2]), [6 * 3 + 1, 6 * 7 + 4]])
    T = guyan(Kg, masters)
    np.testing.assert_array_equal(T[masters], np.eye(masters.size))
    (Ks,) = reduce_matrices(T, Kg)
    rng = np.random.default_rng(1)
    F = np.zeros(keep.size)
    F[masters] = rng.normal(size=masters.size) * 1e3
    Kd = Kg.toarray() if sparse else Kg
    u = np.linalg.solve(Kd, F)
    Xm = np.linalg.solve(Ks, T.T @ F)
    np.testing.assert_allclose(Xm, u[masters], rtol=1e-10, atol=1e-10 * np.max(np.abs(u)))
    # slave recovery is exact too for loads at masters
    np.testing.assert_allclose(T @ Xm, u, rtol=0, atol=1e-10 * np.max(np.abs(u)))
    # loads at slaves condensed as Tᵀ F still give exact master displacements
    F2 = rng.normal(size=keep.size)
    u2 = np.linalg.solve(Kd, F2)
    np.testing.assert_allclose(
        np.linalg.solve(Ks, T.T @ F2), u2[masters], rtol=0, atol=1e-10 * np.max(np.abs(u2))
    )


def test_guyan_sparse_and_dense_agree():
    fe = _fe()
    masters = _node_dofs([0, 10, fe.n_nodes - 1])
    np.testing.assert_allclose(
        guyan(fe.K, masters), guyan(fe.K.toarray(), masters), rtol=0, atol=1e-10
    )


def _feature_nodes(fe, zs):
    return [(f"n{i}", "geometric_feature", z) for i, z in enumerate(zs)]


def test_free_free_condensed_shaft_rigid_modes_and_first_flexible_frequency():
    zs = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45]
    fe = _fe(required_z=zs)
    f_full = _hz(fe.K.toarray(), fe.M.toarray())
    assert np.all(np.abs(f_full[:6]) < 1e-4 * f_full[6])
    sub = condense_shaft(fe, _feature_nodes(fe, zs), name="free")
    f_red = _hz(np.asarray(sub.K), np.asarray(sub.M))
    # six rigid-body modes survive: near-zero eigenvalues relative to the first flexible one
    assert np.all(np.abs(f_red[:6]) ** 2 < 1e-8 * f_red[6] ** 2), f_red[:7]
    assert f_red[6] >= f_full[6] * (1 - 1e-10)  # Rayleigh–Ritz: from above
    assert f_red[6] / f_full[6] - 1 < 0.02, (f_red[6], f_full[6])
    # too few nodes (the two ends only) are far off: the feature nodes are what keeps bending
    ends = condense_shaft(fe, _feature_nodes(fe, [0.0, 0.45]), name="ends")
    f_ends = _hz(np.asarray(ends.K), np.asarray(ends.M))
    assert f_ends[6] / f_full[6] - 1 > 0.1


def test_craig_bampton_closer_than_guyan():
    zs = [0.0, 0.2, 0.45]
    fe = _fe(required_z=zs)
    f_full = _hz(fe.K.toarray(), fe.M.toarray())[6:10]
    nodes = _feature_nodes(fe, zs)
    err = {}
    for n_modes in (0, 2, 6):
        sub = condense_shaft(fe, nodes, name="s", n_modes=n_modes)
        f = _hz(np.asarray(sub.K), np.asarray(sub.M))
        assert np.all(np.abs(f[:6]) < 1e-4 * f[6])
        err[n_modes] = np.abs(f[6:10] / f_full - 1)
        assert np.all(f[6:10] >= f_full * (1 - 1e-10))
    assert np.all(err[2] < err[0]) and np.all(err[6] < err[2])
    assert np.max(err[6]) < 0.1 * np.max(err[0]), err


@pytest.mark.parametrize("sparse_path", [False, True])
def test_craig_bampton_modes_normalised_and_block_diagonal(sparse_path, monkeypatch):
    if sparse_path:
        monkeypatch.setattr(condense, "_DENSE_EIG_MAX", 10)
    fe = _fe(h=0.02)
    K, M = fe.K, fe.M
    masters = _node_dofs([0, fe.n_nodes // 2, fe.n_nodes - 1])
    T, f = craig_bampton(K, M, masters, n_modes=5)
    nm = masters.size
    assert T.shape == (fe.n_dof, nm + 5) and f.shape == (5,)
    assert np.all(np.diff(f) >= 0)  # ascending (bending modes come in degenerate pairs)
    Ks, Ms = reduce_matrices(T, K, M)
    np.testing.assert_allclose(Ms[nm:, nm:], np.eye(5), atol=1e-10)
    np.testing.assert_allclose(np.diag(Ks[nm:, nm:]), (2 * np.pi * f) ** 2, rtol=1e-10)
    off = np.max(np.abs(Ks[nm:, :nm])) / np.max(np.abs(Ks))
    assert off < 1e-10
    np.testing.assert_array_equal(T[masters, nm:], 0.0)
    # fixed-interface frequencies are the eigenvalues of (K_ss, M_ss)
    s = np.setdiff1d(np.arange(fe.n_dof), masters)
    lam = scipy.linalg.eigh(K.toarray()[np.ix_(s, s)], M.toarray()[np.ix_(s, s)], eigvals_only=True)
    ref = np.sqrt(lam[:12]) / (2 * np.pi)
    np.testing.assert_allclose(f, ref[:5], rtol=1e-9)
    # by cut-off: every mode up to f_cut, none above (cut between two distinct frequencies)
    k = 5 + int(np.flatnonzero(ref[6:] > 1.01 * ref[5:-1])[0])
    f_cut = 0.5 * (ref[k] + ref[k + 1])
    T2, f2 = craig_bampton(K, M, masters, f_cut=f_cut)
    np.testing.assert_allclose(f2, ref[: k + 1], rtol=1e-9)
    assert T2.shape[1] == nm + k + 1


def test_reduction_of_skew_and_symmetric_matrices_is_exact():
    fe = _fe(h=0.03)
    T = guyan(fe.K, _node_dofs([0, 5, fe.n_nodes - 1]))
    Ks, Ms, Gs = reduce_matrices(T, fe.K, fe.M, fe.G)
    np.testing.assert_array_equal(Ks, Ks.T)
    np.testing.assert_array_equal(Ms, Ms.T)
    np.testing.assert_array_equal(Gs, -Gs.T)
    assert np.max(np.abs(Gs)) > 0


# ---------------------------------------------------------------- rigid-body vectors


def test_rigid_body_vectors_cross_product_and_null_space():
    rng = np.random.default_rng(3)
    p = rng.normal(size=(4, 3))
    R = rigid_body_vectors(p).reshape(4, 6, 6)
    for k in range(3):
        w = np.eye(3)[k]
        np.testing.assert_allclose(R[:, :3, k], np.broadcast_to(w, (4, 3)))
        np.testing.assert_allclose(R[:, 3:, k], 0.0)
        np.testing.assert_allclose(R[:, :3, 3 + k], np.cross(w, p), rtol=1e-15)
        np.testing.assert_allclose(R[:, 3:, 3 + k], np.broadcast_to(w, (4, 3)))
    # rigid motions are zero-energy for a shaft placed off the origin in the body frame
    fe = _fe(h=0.05)
    pos = np.column_stack([np.full(fe.n_nodes, 0.2), np.full(fe.n_nodes, -0.1), 0.3 + fe.z])
    K = fe.K.toarray()
    assert np.max(np.abs(K @ rigid_body_vectors(pos))) < 1e-9 * np.max(np.abs(K))


# ---------------------------------------------------------------- RBE3


def _ring(n=12, r=0.03, z=0.01, c=(0.1, -0.05)):
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t), np.full(n, z)])


def test_rbe3_reproduces_rigid_motion_for_any_reference_point():
    rng = np.random.default_rng(7)
    x = np.vstack([_ring(), _ring(z=0.03)]) + 1e-3 * rng.normal(size=(24, 3))
    w = rng.uniform(0.2, 2.0, 24)
    for ref in (np.array([0.1, -0.05, 0.02]), np.array([0.3, 0.2, -0.1])):
        W = rbe3_coupling(ref, x, w)
        assert W.shape == (6, 72)
        R = rigid_body_vectors(np.vstack([x, ref])).reshape(25, 6, 6)
        for col in range(6):
            np.testing.assert_allclose(W @ R[:24, :3, col].ravel(), R[24, :, col], atol=1e-13)


def test_rbe3_translation_is_weighted_mean_at_centroid_and_weights_normalise():
    x = _ring(n=8)
    w = np.array([1, 2, 3, 4, 1, 2, 3, 4], float)
    ref = w @ x / w.sum()
    W = rbe3_coupling(ref, x, w)
    rng = np.random.default_rng(0)
    u = rng.normal(size=(8, 3))
    np.testing.assert_allclose(W[:3] @ u.ravel(), w @ u / w.sum(), rtol=1e-13)
    np.testing.assert_allclose(rbe3_coupling(ref, x, 5.0 * w), W, rtol=1e-13)
    np.testing.assert_allclose(rbe3_weights(x, w).sum(), 1.0)
    # equal weights by default
    np.testing.assert_allclose(
        rbe3_coupling(x.mean(0), x), rbe3_coupling(x.mean(0), x, np.ones(8)), rtol=1e-14
    )


def test_rbe3_rotation_of_a_ring_about_its_axis():
    """Tangential displacement r·θ of every node of a bore ring gives θz = θ (least squares)."""
    x = _ring(n=16, r=0.04, c=(0.0, 0.0))
    theta = 1e-3
    u = theta * np.cross([0.0, 0.0, 1.0], x)
    u += 1e-5 * np.array([1.0, 0.0, 0.0])  # plus a translation
    W = rbe3_coupling([0.0, 0.0, x[0, 2]], x)
    np.testing.assert_allclose(W @ u.ravel(), [1e-5, 0, 0, 0, 0, theta], atol=1e-15)
    # an ovalisation (not rigid) gives no rotation and no translation
    t = np.arctan2(x[:, 1], x[:, 0])
    u_oval = 1e-5 * np.column_stack([np.cos(2 * t) * np.cos(t), np.cos(2 * t) * np.sin(t), 0 * t])
    np.testing.assert_allclose(W @ u_oval.ravel(), 0.0, atol=1e-18)


def test_rbe3_bad_input():
    x = _ring(n=4)
    with pytest.raises(ValueError, match="lie on one line"):
        rbe3_coupling([0, 0, 0], np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 2.0]]))
    with pytest.raises(ValueError, match=r"weights\[2\]=-1.0"):
        rbe3_coupling([0, 0, 0], x, [1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="weights sum to zero"):
        rbe3_coupling([0, 0, 0], x, np.zeros(4))
    with pytest.raises(ValueError, match=r"weights has shape \(3,\)"):
        rbe3_coupling([0, 0, 0], x, np.ones(3))
    with pytest.raises(ValueError, match=r"ref_point must have shape \(3,\)"):
        rbe3_coupling([0, 0], x)


def test_condensation_bad_input():
    K = np.eye(6)
    with pytest.raises(ValueError, match="DOF index 6 is outside 0..5"):
        guyan(K, [0, 6])
    with pytest.raises(ValueError, match="DOF index 1 is listed twice"):
        guyan(K, [1, 1])
    with pytest.raises(ValueError, match="masters is empty"):
        guyan(K, np.array([], dtype=int))
    with pytest.raises(ValueError, match="singular"):
        guyan(np.diag([1.0, 1.0, 0.0]), [0])
    with pytest.raises(ValueError, match="exactly one of n_modes or f_cut"):
        craig_bampton(K, K, [0])
    with pytest.raises(ValueError, match="n_modes=7 exceeds the 5 slave DOFs"):
        craig_bampton(K, K, [0], n_modes=7)
    with pytest.raises(ValueError, match=r"matrix 0 has shape \(3, 3\)"):
        reduce_matrices(np.ones((6, 2)), np.eye(3))
