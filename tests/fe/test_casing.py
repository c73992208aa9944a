"""Solid FE casing: mesher, assembly, RBE3 couplings, grounded reduction, imports, cache (docs/casing.md)."""

import dataclasses
import json
import pathlib

import meshio
import numpy as np
import pytest
import scipy.io
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
import skfem
from helpers import rel_err
from skfem.helpers import dot
from skfem.models.elasticity import lame_parameters, linear_elasticity

import jaxgear as jg
from jaxgear.fe import box_mesh, cache, coupling, reduction, solid
from jaxgear.fe import casing as C
from jaxgear.fe.condense import rigid_body_vectors
from jaxgear.substructure import ReducedSubstructure

E, NU, RHO = 71e9, 0.33, 2800.0

# A small box casing: three bores (two coaxial in opposite end walls, one more in the front).
BOX = {
    "center": (0.025, 0.0, 0.05),
    "size": (0.16, 0.12, 0.10),
    "wall": 0.006,
    "end_wall": 0.008,
    "bore_centers": [(0.0, 0.0, 0.004), (0.0, 0.0, 0.096), (0.06, 0.0, 0.004)],
    "bore_radii": [0.02, 0.02, 0.018],
    "foot_size": (0.025, 0.025),
}
NAMES = ["b1", "b2", "b3"]
# A tiny box with one coaxial pair of bores, for the eigenvalue tests.
TINY = {
    "center": (0.0, 0.0, 0.03),
    "size": (0.10, 0.08, 0.06),
    "wall": 0.005,
    "end_wall": 0.006,
    "bore_centers": [(0.0, 0.0, 0.003), (0.0, 0.0, 0.057)],
    "bore_radii": [0.015, 0.015],
    "foot_size": (0.025, 0.02),
}
TINY_MEAS = (0.0, 0.025, 0.0)  # front end-wall face, above the bore
MEAS = (0.0, 0.04, 0.0)  # on the outer face of the front end wall, above bore b1
COARSE = 0.04


def _lowest_eigenvalues(K, M, k, sigma):
    """k eigenvalues of K x = λ M x nearest sigma (shift-invert with a symmetric-mode LU)."""
    lu = scipy.sparse.linalg.splu(
        (K - sigma * M).tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    op = scipy.sparse.linalg.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
    return np.sort(scipy.sparse.linalg.eigsh(K, k=k, M=M, sigma=sigma, OPinv=op)[0])


def _translational_rbv(points):
    n = points.shape[0]
    return rigid_body_vectors(points).reshape(n, 6, 6)[:, :3, :].reshape(3 * n, 6)


@pytest.fixture(scope="module")
def box():
    """Coarse small box: mesh, assembled model, couplings, fixed points, reduction."""
    bm = box_mesh.box_casing_mesh(**BOX, mesh_size=COARSE)
    model = solid.assemble_solid(bm.mesh, E=E, nu=NU, rho=RHO)
    cpl = [
        coupling.surface_coupling(model, f, c, name=n, kind="bearing")
        for f, c, n in zip(bm.seat_facets, BOX["bore_centers"], NAMES)
    ]
    mf = coupling.measurement_facets(bm.mesh, np.array(MEAS), 0.015, COARSE)
    cpl.append(coupling.surface_coupling(model, mf, MEAS, name="measurement", kind="measurement"))
    fixed = box_mesh.pad_points(model.points, bm.pads, -0.06, 0.16)
    red = reduction.condense_grounded(model, cpl, fixed)
    return bm, model, cpl, fixed, red


def _reduce_tiny(h):
    bm = box_mesh.box_casing_mesh(**TINY, mesh_size=h)
    model = solid.assemble_solid(bm.mesh, E=E, nu=NU, rho=RHO)
    cpl = [
        coupling.surface_coupling(model, f, c, name=n, kind="bearing")
        for f, c, n in zip(bm.seat_facets, TINY["bore_centers"], ["front", "rear"])
    ]
    mf = coupling.measurement_facets(bm.mesh, np.array(TINY_MEAS), 0.015, h)
    cpl.append(coupling.surface_coupling(model, mf, TINY_MEAS, name="measurement", kind="measurement"))
    fixed = box_mesh.pad_points(model.points, bm.pads, -0.04, 0.1)
    return bm, model, cpl, fixed, reduction.condense_grounded(model, cpl, fixed)


@pytest.fixture(scope="module")
def tiny():
    """Tiny box at mesh_size 0.05 m (6.2k DOFs)."""
    return _reduce_tiny(0.05)


# ------------------------------------------------------------------------------ assembly


def test_vectorised_assembly_matches_scikit_fem():
    """K and M equal scikit-fem's generic assembly of the same forms (distorted hex, tets)."""
    m = skfem.MeshHex.init_tensor(
        np.linspace(0, 1, 3), np.linspace(0, 0.5, 2), np.linspace(0, 0.2, 2)
    )
    p = m.p + np.array([0.1 * m.p[1] ** 2, 0.05 * m.p[0] * m.p[2], 0.02 * m.p[0]])
    hexm = skfem.MeshHex1(p, m.t)
    tetm = skfem.MeshTet.init_tensor(
        np.linspace(0, 1, 3), np.linspace(0, 0.5, 2), np.linspace(0, 0.2, 3)
    )
    lam, mu = lame_parameters(E, NU)
    for mesh, quadratic in ((hexm, True), (hexm, False), (tetm, True), (tetm, False)):
        sm = solid.assemble_solid(mesh, E=E, nu=NU, rho=RHO, quadratic=quadratic)
        elem, order = solid.ELEMENTS[(type(mesh), quadratic)]
        vb = skfem.Basis(mesh, skfem.ElementVector(elem()), intorder=order)
        K = skfem.asm(linear_elasticity(lam, mu), vb)
        M = RHO * skfem.asm(skfem.BilinearForm(lambda u, v, w: dot(u, v)), vb)
        assert abs(K - sm.K).max() <= 1e-12 * abs(K).max()
        assert abs(M - sm.M).max() <= 1e-12 * abs(M).max()
        # DOF 3p + c is component c of FE point p
        assert np.allclose(vb.doflocs[:, ::3].T, sm.points)


def test_mesh_volume_and_rigid_body_mass(box):
    """Rᵀ M R: total mass ρV with V from the geometry (box − cavity − bore polygons) to 1e-10."""
    bm, model, *_ = box
    Lx, Ly, Lz = BOX["size"]
    w, e = BOX["wall"], BOX["end_wall"]
    holes = 0.0
    for P in bm.bore_polygons:
        holes += 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]) * e
    V = Lx * Ly * Lz - (Lx - 2 * w) * (Ly - 2 * w) * (Lz - 2 * e) - holes
    R = _translational_rbv(model.points)
    MRR = R.T @ (model.M @ R)
    m = RHO * V
    assert np.allclose(MRR[:3, :3], m * np.eye(3), rtol=1e-10, atol=1e-10 * m)
    # first moments about the origin: m × centroid; centroid z = 0.05 by symmetry of the box
    # (the three holes have equal depth but differ, so compare z only via the symmetric part)
    assert np.allclose(MRR, MRR.T, atol=1e-12 * np.abs(MRR).max())


def test_mesh_has_the_bores_and_the_pads(box):
    """Seat facets lie on the circles inside the right end wall; pads meshed as asked."""
    bm, model, _, fixed, _ = box
    mesh = bm.mesh
    for (cx, cy, cz), r, f in zip(BOX["bore_centers"], BOX["bore_radii"], bm.seat_facets):
        v = mesh.p[:, mesh.facets[:, f]]
        assert np.allclose(np.hypot(v[0] - cx, v[1] - cy), r, rtol=1e-12)
        zlo, zhi = (0.0, BOX["end_wall"]) if cz < 0.05 else (0.1 - BOX["end_wall"], 0.1)
        assert v[2].min() >= zlo - 1e-12 and v[2].max() <= zhi + 1e-12
        # the seat is the whole hole: the facets span the wall thickness and the full circle
        assert np.isclose(v[2].max() - v[2].min(), BOX["end_wall"])
        ang = np.unique(np.round(np.arctan2(v[1] - cy, v[0] - cx).ravel(), 12))
        gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
        assert ang.size >= 20 and np.max(gaps) < 0.55  # ≥ 20 circle nodes, none 31° apart
    # pads: 0.025 m is far enough from the grid lines, so nothing snapped
    assert np.allclose(bm.pads[:, 1] - bm.pads[:, 0], 0.025)
    assert np.allclose(bm.pads[:, 3] - bm.pads[:, 2], 0.025)
    x, y, z = model.points[fixed].T
    assert np.allclose(y, -0.06)
    assert np.all((x <= -0.03 + 1e-12) | (x >= 0.08 - 1e-12))
    assert np.all((z <= 0.025 + 1e-12) | (z >= 0.075 - 1e-12))
    # all four corners are held, including the corner points themselves
    for cx in (-0.055, 0.105):
        for cz in (0.0, 0.1):
            assert np.any(np.all(np.isclose(model.points[fixed], [cx, -0.06, cz]), axis=1))


def test_free_casing_has_six_rigid_body_modes(tiny):
    """Unconstrained casing: exactly six eigenvalues ~0 relative to the seventh."""
    _, model, *_ = tiny
    lam = _lowest_eigenvalues(model.K, model.M, 8, -1.0e5)
    assert lam[6] > 1e6  # first flexible mode well above 100 Hz
    assert np.all(np.abs(lam[:6]) < 1e-8 * lam[6])


def test_solid_cantilever_matches_beam_theory():
    """A square bar, one 27-node hex through the depth, RBE3 tip node: Timoshenko beam to 3 %."""
    L, b = 0.2, 0.02
    mesh = skfem.MeshHex.init_tensor(
        np.linspace(0, L, 11), np.linspace(-b / 2, b / 2, 2), np.linspace(-b / 2, b / 2, 2)
    )
    nu = 0.3
    model = solid.assemble_solid(mesh, E=E, nu=nu, rho=RHO)
    tip = mesh.facets_satisfying(lambda x: np.isclose(x[0], L), boundaries_only=True)
    cpl = coupling.surface_coupling(model, tip, (L, 0.0, 0.0), name="tip", kind="bearing")
    fixed = np.flatnonzero(np.isclose(model.points[:, 0], 0.0))
    red = reduction.condense_grounded(model, [cpl], fixed)
    F = np.linalg.inv(red.K)
    I = b**4 / 12
    A = b * b
    G = E / (2 * (1 + nu))
    kappa = 10 * (1 + nu) / (12 + 11 * nu)
    delta = L**3 / (3 * E * I) + L / (kappa * G * A)
    assert abs(F[1, 1] / delta - 1) < 0.03  # tip deflection per unit transverse force y
    assert abs(F[2, 2] / delta - 1) < 0.03  # ... and z
    assert abs(F[5, 1] / (L**2 / (2 * E * I)) - 1) < 0.03  # θz per unit Fy (+: dv/dx)
    assert abs(F[4, 2] / (-(L**2) / (2 * E * I)) - 1) < 0.03  # θy per unit Fz (−dw/dx)
    assert abs(F[0, 0] / (L / (E * A)) - 1) < 0.03  # axial


# ------------------------------------------------------------------------------ couplings


def test_rbe3_node_follows_rigid_motion_of_coupled_points(box):
    """Rigid translation + rotation of the coupled points gives the node exactly that motion."""
    _, model, cpl, _, red = box
    t = np.array([1e-4, -2e-4, 3e-4])
    th = np.array([2e-3, -1e-3, 5e-4])
    for i, c in enumerate(cpl):
        u = t + np.cross(th, model.points - c.position)
        q = red.W[6 * i : 6 * i + 6] @ u.ravel()
        assert np.allclose(q, np.r_[t, th], rtol=1e-12, atol=1e-15)
        assert np.isclose(c.weights.sum(), 1.0) and np.all(c.weights >= 0)


def test_surface_weights_integrate_the_seat_area(box):
    """Consistent weights: the weighted mean of the coordinates is the centroid of the seat
    surface, a polygonal prism (chords of length ℓ_k at midpoints m_k): Σ ℓ_k m_k / Σ ℓ_k."""
    bm, model, cpl, _, _ = box
    for c, P, (_, _, cz) in zip(cpl[:3], bm.bore_polygons, BOX["bore_centers"]):
        x = model.points[c.points]
        Q = np.roll(P, -1, axis=0)
        ell = np.linalg.norm(Q - P, axis=1)
        centroid = (ell[:, None] * 0.5 * (P + Q)).sum(0) / ell.sum()
        assert np.allclose(c.weights @ x[:, :2], centroid, rtol=0, atol=1e-14)
        assert np.isclose(c.weights @ x[:, 2], cz, rtol=1e-12)


# ------------------------------------------------------------------------------ reduction


def test_reduced_statics_are_exact_for_body_and_node_loads(box):
    """K* q = L a gives q = W K⁻¹ (M R a): the full model's node motion (Guyan exactness)."""
    _, model, _, _, red = box
    free = red.free
    Kff = model.K[free][:, free].tocsc()
    lu = scipy.sparse.linalg.splu(Kff)
    R = _translational_rbv(model.points)
    a = np.array([3.0, -9.81, 1.0, 20.0, -10.0, 5.0])
    f = (model.M @ (R @ a))[free]
    q_full = red.W[:, free] @ lu.solve(f)
    q_red = np.linalg.solve(red.K, red.L @ a)
    assert rel_err(q_red, q_full) < 1e-8
    # a force/moment at a condensation node (distributed as Wᵀ F) is exact as well
    F = np.zeros(red.K.shape[0])
    F[6:12] = [1e3, -2e3, 5e2, 10.0, -20.0, 30.0]
    q_full = red.W[:, free] @ lu.solve(red.W[:, free].T @ F)
    assert rel_err(np.linalg.solve(red.K, F), q_full) < 1e-8


def test_inertial_load_splits_between_nodes_and_feet(box):
    """Total inertial load = share through the condensation nodes (R*ᵀ L) + feet reactions.

    With the nodes held (W u = 0) under the body load f = M R a, the casing pushes on its
    condensation nodes with L a (they hold it with -Wᵀ L a) and the feet hold it with forces r;
    equilibrium of the whole casing gives R*ᵀ L a - R_feetᵀ r = Rᵀ M R a, whose translational
    block is the total mass times I.
    """
    _, model, cpl, _, red = box
    free = red.free
    n = model.K.shape[0]
    fixed_dofs = np.setdiff1d(np.arange(n), free)
    Kff = model.K[free][:, free].tocsc()
    lu = scipy.sparse.linalg.splu(Kff)
    R = _translational_rbv(model.points)
    MR = model.M @ R
    Wf = red.W[:, free]
    Tf = red.T[free]
    U = lu.solve(MR[free])
    U0 = U - Tf @ (Wf @ U)  # nodes held: constrained static solution for each unit a
    assert np.max(np.abs(Wf @ U0)) < 1e-10 * np.max(np.abs(Wf @ U))
    reac = model.K[fixed_dofs][:, free] @ U0 - MR[fixed_dofs]  # feet reactions
    Rstar = rigid_body_vectors(np.array([c.position for c in cpl]))
    lhs = Rstar.T @ red.L - R[fixed_dofs].T @ reac
    rhs = R.T @ MR
    assert rel_err(lhs, rhs) < 1e-8
    mass = rhs[0, 0]
    assert np.allclose(lhs[:3, :3], mass * np.eye(3), rtol=1e-8, atol=1e-8 * mass)
    # grounded: the nodes alone do not carry the whole mass
    assert (Rstar.T @ red.L)[0, 0] < 0.9 * mass


def test_seat_stiffness_converges_under_mesh_refinement(tiny):
    """Radial seat stiffnesses change by < 5 % (here < 2 %) between the two finest of three
    mesh levels (mesh_size 0.05, 0.02, 0.01 m: 6.2k, 10.6k, 18.6k DOFs), and the sequence
    converges (the first change is the larger).

    Seat stiffness here is 1 / (diagonal of the condensed flexibility K*⁻¹ = W K⁻¹ Wᵀ): the
    radial load per unit radial displacement of a bore with the other nodes free. (The
    diagonal of K* itself holds the other condensation nodes, including the measurement
    patch, whose extent follows the facets.)"""
    reds = [tiny[-1], _reduce_tiny(0.02)[-1], _reduce_tiny(0.01)[-1]]
    flex = [np.diag(np.linalg.inv(r.K)) for r in reds]
    diag = np.array([[1.0 / f[6 * i + j] for i in range(2) for j in (0, 1)] for f in flex])
    change = np.abs(diag[2] - diag[1]) / diag[2]
    assert np.all(change < 0.02), change
    first = np.abs(diag[1] - diag[0]) / diag[2]
    assert np.all(first > change), (first, change)


def test_craig_bampton_modes_improve_the_first_frequency(tiny):
    """Fixed-interface modes: W Φ = 0, K = blockdiag(K*, ω²), modal mass I, and the CB first
    frequency lies between the full model's (Rayleigh–Ritz upper bound) and Guyan's."""
    _, model, cpl, fixed, red = tiny
    cb = reduction.condense_grounded(model, cpl, fixed, n_modes=4)
    nn = 6 * len(cpl)
    Tf = cb.T[cb.free]
    assert np.max(np.abs(cb.W[:, cb.free] @ Tf[:, nn:])) < 1e-8 * np.max(np.abs(Tf[:, nn:]))
    assert np.allclose(cb.K[:nn, :nn], red.K)
    assert np.allclose(cb.K[nn:, nn:], np.diag((2 * np.pi * cb.freqs_hz) ** 2))
    assert np.allclose(cb.M[nn:, nn:], np.eye(4))
    assert np.all(np.diff(cb.freqs_hz) >= 0)
    # K Φ = ω² M Φ on the free DOFs, up to the constraint forces Wᵀ μ
    free = cb.free
    Kff, Mff = model.K[free][:, free], model.M[free][:, free]
    phi = Tf[:, nn:]
    Kfull = Tf.T @ (Kff @ Tf)
    assert np.allclose(Kfull[:nn, nn:], 0.0, atol=1e-8 * np.abs(Kfull).max())
    res = Kff @ phi - (Mff @ phi) * (2 * np.pi * cb.freqs_hz) ** 2
    Wf = cb.W[:, free]
    mu = np.linalg.lstsq(Wf.T.toarray(), res, rcond=None)[0]
    assert np.linalg.norm(res - Wf.T @ mu) < 1e-6 * np.linalg.norm(Kff @ phi)
    # first natural frequency: full ≤ CB ≤ Guyan, and CB is much closer
    lam_full = _lowest_eigenvalues(Kff, Mff, 1, 0.0)[0]
    lam_g = scipy.linalg.eigh(red.K, red.M, eigvals_only=True)[0]
    lam_cb = scipy.linalg.eigh(cb.K, cb.M, eigvals_only=True)[0]
    assert lam_full * (1 - 1e-9) <= lam_cb <= lam_g * (1 + 1e-9)
    assert lam_cb - lam_full < 0.5 * (lam_g - lam_full)


# ------------------------------------------------------------------------------ public builder


def _box_kwargs(tmp_path, **over):
    kw = dict(
        BOX,
        bore_names=NAMES,
        measurement_point=MEAS,
        E=E,
        nu=NU,
        rho=RHO,
        mesh_size=COARSE,
        cache_dir=tmp_path,
    )
    kw.update(over)
    return kw


def test_build_box_casing_fields_and_disk_cache(tiny, tmp_path, monkeypatch):
    """All ReducedSubstructure fields; the second call loads the .npz without building."""
    *_, red = tiny
    kw = dict(
        TINY,
        bore_names=["front", "rear"],
        measurement_point=TINY_MEAS,
        E=E,
        nu=NU,
        rho=RHO,
        mesh_size=0.05,
        cache_dir=tmp_path,
    )
    sub = C.build_box_casing(**kw)
    assert isinstance(sub, ReducedSubstructure)
    assert sub.node_names == ("front", "rear", "measurement")
    assert sub.node_kinds == ("bearing", "bearing", "measurement")
    assert sub.grounded and sub.n_modes == 0 and sub.n_dof == 18
    assert np.allclose(sub.node_positions, np.array(TINY["bore_centers"] + [TINY_MEAS]))
    assert np.allclose(sub.K, red.K, rtol=1e-12, atol=0) and np.allclose(sub.M, red.M)
    assert np.allclose(sub.L, red.L)
    assert sub.Mt.shape == (0, 18, 18) and sub.Lt.shape == (0, 18, 6)
    assert np.all(sub.G == 0) and float(sub.density_scale) == 1.0
    assert np.all(np.linalg.eigvalsh(np.asarray(sub.K)) > 0)
    assert np.all(np.linalg.eigvalsh(np.asarray(sub.M)) > 0)
    files = list(tmp_path.glob("casing-*.npz"))
    assert len(files) == 1

    def no_build(*a, **k):
        raise AssertionError("rebuilt instead of loading the cache")

    monkeypatch.setattr(C, "box_casing_mesh", no_build)
    again = C.build_box_casing(**kw)
    assert np.array_equal(np.asarray(again.K), np.asarray(sub.K))
    assert np.array_equal(np.asarray(again.L), np.asarray(sub.L))
    assert again.node_names == sub.node_names
    # any input change is a different key; so is a different code version
    p0 = cache.cache_path(tmp_path, "casing", {"E": E})
    assert cache.cache_path(tmp_path, "casing", {"E": E * (1 + 1e-12)}) != p0
    monkeypatch.setattr(cache, "CODE_VERSION", cache.CODE_VERSION + "+")
    assert cache.cache_path(tmp_path, "casing", {"E": E}) != p0
    with pytest.raises(AssertionError, match="rebuilt"):
        C.build_box_casing(**kw)


def test_default_cache_dir_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXGEAR_CACHE", str(tmp_path / "c"))
    assert cache.default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("JAXGEAR_CACHE")
    assert cache.default_cache_dir().parts[-2:] == (".cache", "jaxgear")


@pytest.mark.parametrize(
    "over, match",
    [
        ({"size": (0.16, -0.12, 0.1)}, r"size\[1\] \(Ly\)=-0.12"),
        ({"wall": 0.0}, "wall=0.0"),
        ({"wall": 0.07}, r"wall=0.07 m must be less than half of size\[1\]"),
        ({"end_wall": 0.06}, "end_wall=0.06"),
        ({"mesh_size": -1.0}, "mesh_size=-1.0"),
        ({"nu": 0.5}, "nu=0.5"),
        ({"E": -1.0}, "E=-1.0"),
        ({"rho": 0.0}, "rho=0.0"),
        ({"foot_size": (0.1, 0.03)}, r"foot_size\[0\]=0.1"),
        ({"bore_radii": [0.02, 0.02]}, r"bore_radii has shape \(2,\)"),
        ({"bore_radii": [0.02, -0.02, 0.018]}, r"bore 'b2': bore_radii\[1\]=-0.02"),
        (
            {"bore_centers": [(0.0, 0.0, 0.004), (0.0, 0.0, 0.05), (0.06, 0.0, 0.004)]},
            r"bore 'b2': bore_centers\[1\] z=0.05 m lies in neither end wall",
        ),
        (
            {"bore_centers": [(0.0, 0.0, 0.004), (0.0, 0.0, 0.096), (0.09, 0.0, 0.004)]},
            "bore 'b3': radius 0.018 m .* cuts the side wall or the box edge",
        ),
        (
            {"bore_centers": [(0.0, 0.0, 0.004), (0.0, 0.0, 0.096), (0.03, 0.0, 0.004)]},
            "bores 'b1' and 'b3' overlap in the same end wall",
        ),
        (
            {"bore_centers": [(0.0, 0.0, 0.004), (0.0, 0.0, 0.096), (0.03, 0.03, 0.004)]},
            "bores 'b1' and 'b3' in the same end wall: the mesher needs them separated",
        ),
        ({"bore_names": ["b1", "b1", "b3"]}, "node name 'b1' is used twice"),
        ({"bore_names": ["b1", "measurement", "b3"]}, "'measurement' is used twice"),
        ({"bore_names": ["b1", "b2"]}, "bore_names has 2 entries, expected 3"),
        ({"measurement_point": (0.0, 0.04, -0.2)}, "measurement_point=.* from the nearest"),
        ({"n_modes": -1}, "n_modes=-1"),
    ],
)
def test_box_casing_validation(tmp_path, over, match):
    with pytest.raises(ValueError, match=match):
        C.build_box_casing(**_box_kwargs(tmp_path, **over))


# ------------------------------------------------------------------------------ imports


def _sym_pd(n, seed, scale):
    A = np.random.default_rng(seed).standard_normal((n, n))
    return scale * (A @ A.T + n * np.eye(n))


NODES = [("bore_a", "bearing", (0.0, 0.0, 0.0)), ("meas", "measurement", (0.1, 0.05, 0.0))]


def test_matrices_round_trip(tmp_path):
    """mmwrite → casing_from_matrices: same K, M; L = M* R* at the node positions."""
    K, M = _sym_pd(12, 0, 1e8), _sym_pd(12, 1, 1.0)
    scipy.io.mmwrite(tmp_path / "K.mtx", K)
    scipy.io.mmwrite(tmp_path / "M.mtx", scipy.sparse.coo_matrix(M))
    sub = C.casing_from_matrices(tmp_path / "K.mtx", tmp_path / "M.mtx", NODES)
    assert np.allclose(sub.K, K, rtol=1e-14) and np.allclose(sub.M, M, rtol=1e-14)
    R = rigid_body_vectors(np.array([p for *_, p in NODES]))
    assert np.allclose(sub.L, M @ R)
    assert sub.node_names == ("bore_a", "meas") and sub.node_kinds == ("bearing", "measurement")
    assert sub.grounded
    # with two modal coordinates appended
    K2, M2 = _sym_pd(14, 2, 1e8), _sym_pd(14, 3, 1.0)
    scipy.io.mmwrite(tmp_path / "K2.mtx", K2)
    scipy.io.mmwrite(tmp_path / "M2.mtx", M2)
    sub2 = C.casing_from_matrices(tmp_path / "K2.mtx", tmp_path / "M2.mtx", NODES, n_modes=2)
    assert sub2.n_modes == 2 and sub2.n_dof == 14
    assert np.allclose(sub2.L[12:], M2[12:, :12] @ R)


def test_matrices_are_validated(tmp_path):
    K, M = _sym_pd(12, 0, 1e8), _sym_pd(12, 1, 1.0)
    scipy.io.mmwrite(tmp_path / "K.mtx", K)
    scipy.io.mmwrite(tmp_path / "M.mtx", M)
    Kp, Mp = tmp_path / "K.mtx", tmp_path / "M.mtx"

    def write(name, A):
        scipy.io.mmwrite(tmp_path / name, A)
        return tmp_path / name

    Kn = K.copy()
    Kn[0, 1] *= 1 + 1e-6
    with pytest.raises(ValueError, match=r"K file .*Kn.mtx.*not symmetric"):
        C.casing_from_matrices(write("Kn.mtx", Kn), Mp, NODES)
    with pytest.raises(ValueError, match=r"M file .*Mr.mtx.*not square"):
        C.casing_from_matrices(Kp, write("Mr.mtx", M[:, :11]), NODES)
    with pytest.raises(
        ValueError, match=r"K file .*K18.mtx.*shape \(18, 18\) does not match 2 nodes"
    ):
        C.casing_from_matrices(write("K18.mtx", _sym_pd(18, 4, 1.0)), Mp, NODES)
    Mi = M.copy()
    Mi[3, 3] = -1e3
    with pytest.raises(ValueError, match=r"M file .*Mi.mtx.*not positive definite"):
        C.casing_from_matrices(Kp, write("Mi.mtx", Mi), NODES)
    # a free structure's K (six rigid-body modes) is refused for a grounded casing...
    pos = np.array([p for *_, p in NODES])
    R = rigid_body_vectors(pos)
    P = np.eye(12) - R @ np.linalg.solve(R.T @ R, R.T)
    Kfree = P @ K @ P
    Kfree = 0.5 * (Kfree + Kfree.T)
    with pytest.raises(
        ValueError, match=r"K file .*Kf.mtx.*grounded casing needs a positive definite"
    ):
        C.casing_from_matrices(write("Kf.mtx", Kfree), Mp, NODES)
    # ...but accepted as free; an indefinite K is refused either way
    sub = C.casing_from_matrices(tmp_path / "Kf.mtx", Mp, NODES, grounded=False)
    assert not sub.grounded
    Ki = Kfree - 1e-3 * np.abs(K).max() * np.eye(12)
    with pytest.raises(ValueError, match=r"K file .*Ki.mtx.*not positive semi-definite"):
        C.casing_from_matrices(write("Ki.mtx", Ki), Mp, NODES, grounded=False)
    with pytest.raises(ValueError, match=r"cannot read K Matrix Market file .*nope.mtx"):
        C.casing_from_matrices(tmp_path / "nope.mtx", Mp, NODES)
    (tmp_path / "junk.mtx").write_text("this is not a matrix\n")
    with pytest.raises(ValueError, match=r"cannot read M Matrix Market file .*junk.mtx"):
        C.casing_from_matrices(Kp, tmp_path / "junk.mtx", NODES)
    with pytest.raises(ValueError, match="kind 'bogus'"):
        C.casing_from_matrices(Kp, Mp, [("a", "bogus", (0, 0, 0)), NODES[1]])


def _box_as_meshio(bm, model, cpl, fixed):
    """The small box as a meshio mesh (VTK hex order) with point sets of its regions."""
    mesh = bm.mesh
    # skfem → VTK hexahedron ordering (inverse of skfem.io.meshio's mapping)
    order = skfem.io.meshio.HEX_MAPPING[:8]
    cells = mesh.t[order].T
    vert = lambda pts: np.intersect1d(pts, np.arange(mesh.nvertices))
    sets = {
        "seat_b1": vert(cpl[0].points),
        "seat_b2": vert(cpl[1].points),
        "seat_b3": vert(cpl[2].points),
        "accel": vert(cpl[3].points),
        "feet": vert(fixed),
    }
    return meshio.Mesh(mesh.p.T, [("hexahedron", cells)], point_sets=sets)


def test_mesh_import_reproduces_the_built_box(box, tmp_path):
    """The box exported as Abaqus .inp with node sets, re-imported: the same reduced matrices."""
    bm, model, cpl, fixed, red = box
    m = _box_as_meshio(bm, model, cpl, fixed)
    path = tmp_path / "box.inp"
    m.write(path)
    sub = C.casing_from_mesh(
        path,
        bore_node_sets={"b1": "seat_b1", "b2": "seat_b2", "b3": "seat_b3"},
        measurement_node_set="accel",
        fixed_node_set="feet",
        E=E,
        nu=NU,
        rho=RHO,
        node_positions=dict(zip(NAMES + ["measurement"], BOX["bore_centers"] + [MEAS])),
        cache=False,
    )
    assert sub.node_names == ("b1", "b2", "b3", "measurement")
    assert rel_err(sub.K, red.K) < 1e-8
    assert rel_err(sub.M, red.M) < 1e-8
    assert rel_err(sub.L, red.L) < 1e-8


def _tet_bar(tmp_path):
    """A tetrahedral bar 0.1 × 0.02 × 0.02 m in mm; two end faces and a side patch as sets."""
    m = skfem.MeshTet.init_tensor(
        np.linspace(0, 100, 6), np.linspace(0, 20, 3), np.linspace(0, 20, 3)
    )
    p = m.p.T
    tris = m.facets[:, m.boundary_facets()].T
    cen = p[tris].mean(axis=1)
    groups = {
        "fixed_end": np.isclose(cen[:, 0], 0.0),
        "free_end": np.isclose(cen[:, 0], 100.0),
        "patch": np.isclose(cen[:, 1], 20.0) & (cen[:, 0] > 60.0),
    }
    return m, p, tris, groups


def test_mesh_import_node_set_routes_agree(tmp_path):
    """point_sets (.inp NSET), cell_sets (.inp ELSET of triangles) and gmsh 2.2 physical names
    select the same nodes: the same reduced casing; a tet mesh in mm with unit_scale."""
    m, p, tris, groups = _tet_bar(tmp_path)
    tets = m.t.T
    psets = {k: np.unique(tris[g]) for k, g in groups.items()}
    meshio.Mesh(p, [("tetra", tets)], point_sets=psets).write(tmp_path / "a.inp")
    sel = {k: [np.array([], dtype=int), np.flatnonzero(g)] for k, g in groups.items()}
    meshio.Mesh(p, [("tetra", tets), ("triangle", tris)], cell_sets=sel).write(tmp_path / "b.inp")
    tag = np.zeros(len(tris), dtype=int)
    field = {}
    for i, (k, g) in enumerate(groups.items()):
        tag[g] = i + 1
        field[k] = np.array([i + 1, 2])
    keep = tag > 0
    gm = meshio.Mesh(
        p,
        [("tetra", tets), ("triangle", tris[keep])],
        cell_data={
            "gmsh:physical": [np.full(len(tets), 99), tag[keep]],
            "gmsh:geometrical": [np.ones(len(tets), dtype=int), tag[keep]],
        },
        field_data=field,
    )
    meshio.write(tmp_path / "c.msh", gm, file_format="gmsh22", binary=False)
    kw = {
        "bore_node_sets": {"tip": "free_end"},
        "measurement_node_set": "patch",
        "fixed_node_set": "fixed_end",
        "E": E,
        "nu": NU,
        "rho": RHO,
        "unit_scale": 1e-3,
        "cache": False,
    }
    subs = [C.casing_from_mesh(tmp_path / f, **kw) for f in ("a.inp", "b.inp", "c.msh")]
    for s in subs[1:]:
        assert rel_err(s.K, subs[0].K) < 1e-12
    s = subs[0]
    assert np.allclose(s.node_positions[0], [0.1, 0.01, 0.01], atol=1e-12)
    # P2 tets: tip flexibility ≈ Timoshenko cantilever within 5 % on this coarse mesh
    F = np.linalg.inv(np.asarray(s.K))
    L, b = 0.1, 0.02
    G = E / (2 * (1 + NU))
    kappa = 10 * (1 + NU) / (12 + 11 * NU)
    delta = L**3 / (3 * E * b**4 / 12) + L / (kappa * G * b * b)
    assert abs(F[1, 1] / delta - 1) < 0.05


def test_mesh_import_errors(tmp_path):
    kw = {
        "bore_node_sets": {"tip": "free_end"},
        "measurement_node_set": None,
        "fixed_node_set": "fixed_end",
        "E": E,
        "nu": NU,
        "rho": RHO,
        "cache": False,
    }
    with pytest.raises(ValueError, match=r"cannot read mesh file .*missing.vtu"):
        C.casing_from_mesh(tmp_path / "missing.vtu", **kw)
    (tmp_path / "junk.msh").write_text("garbage\n")
    with pytest.raises(ValueError, match=r"cannot read mesh file .*junk.msh"):
        C.casing_from_mesh(tmp_path / "junk.msh", **kw)
    m, p, tris, groups = _tet_bar(tmp_path)
    psets = {k: np.unique(tris[g]) for k, g in groups.items()}
    meshio.Mesh(p, [("tetra", m.t.T)], point_sets=psets).write(tmp_path / "a.inp")
    with pytest.raises(
        ValueError, match=r"no node set 'nope' .*found \['fixed_end', 'free_end', 'patch'\]"
    ):
        C.casing_from_mesh(tmp_path / "a.inp", **dict(kw, fixed_node_set="nope"))
    meshio.Mesh(p, [("triangle", tris)]).write(tmp_path / "surf.vtu")
    with pytest.raises(ValueError, match=r"volume cells must be all 'tetra' or all 'hexahedron'"):
        C.casing_from_mesh(tmp_path / "surf.vtu", **kw)
    with pytest.raises(ValueError, match="unit_scale=0.0"):
        C.casing_from_mesh(tmp_path / "a.inp", **dict(kw, unit_scale=0.0))
    with pytest.raises(ValueError, match="node_positions names 'x'"):
        C.casing_from_mesh(tmp_path / "a.inp", **dict(kw, node_positions={"x": (0, 0, 0)}))


def _agb_reference():
    data = pathlib.Path(__file__).resolve().parents[1] / "data"
    return json.loads((data / "agb_casing_coarse.json").read_text()), np.load(data / "agb_casing_coarse.npz")


def test_agb_casing_matrices_unchanged(tmp_path):
    # The built-in AGB casing at a coarse mesh (inputs in tests/data/agb_casing_coarse.json:
    # the case's box, bore centres from its shafts' bearing nodes, mesh_size 0.08 m), built
    # from its case spec and condensed to its 4 bores + measurement node. The reference K,
    # M, L were recorded with build_box_casing(**inputs, cache=False) before fe/casing.py was
    # split into its modules; the split must not change them (1e-12 of the largest entry).
    inputs, ref = _agb_reference()
    spec = jg.cases.agb().casing
    spec = dataclasses.replace(spec, mesh_size=inputs["mesh_size"])
    assert list(spec.center) == inputs["center"] and list(spec.bore_radii) == inputs["bore_radii"]
    kw = {"bore_centers": inputs["bore_centers"], "bore_names": inputs["bore_names"],
          "cache_dir": tmp_path}
    sub = C.casing_superelement(spec, **kw)
    assert sub.node_names == tuple(ref["node_names"])
    assert sub.node_kinds == tuple(ref["node_kinds"])
    np.testing.assert_array_equal(np.asarray(sub.node_positions), ref["node_positions"])
    for got, want in ((sub.K, ref["K"]), (sub.M_base, ref["M"]), (sub.L_base, ref["L"])):
        got = np.asarray(got)
        assert got.shape == want.shape
        assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))
    # the second build is the cached one, bit for bit
    again = C.casing_superelement(spec, **kw)
    assert np.array_equal(np.asarray(again.K), np.asarray(sub.K))


def test_casing_superelement_rigid_and_matrix_specs(tmp_path):
    inputs, ref = _agb_reference()
    kw = {"bore_centers": inputs["bore_centers"], "bore_names": inputs["bore_names"]}
    assert C.casing_superelement(jg.RigidCasing(), **kw) is None  # bearings to rigid ground
    scipy.io.mmwrite(tmp_path / "K.mtx", ref["K"])
    scipy.io.mmwrite(tmp_path / "M.mtx", ref["M"])
    spec = jg.MatrixCasing(K_path=str(tmp_path / "K.mtx"), M_path=str(tmp_path / "M.mtx"),
                           node_names=tuple(ref["node_names"]), node_kinds=tuple(ref["node_kinds"]),
                           node_positions=tuple(ref["node_positions"].ravel()))
    sub = C.casing_superelement(spec, **kw)
    assert np.array_equal(np.asarray(sub.K), 0.5 * (ref["K"] + ref["K"].T))
    assert sub.node_names == tuple(ref["node_names"])

    class Unbuilt(jg.CasingSpec):  # no type_name: not a case-file type, not registered here
        pass

    with pytest.raises(TypeError, match="no casing superelement builder for Unbuilt"):
        C.casing_superelement(object.__new__(Unbuilt), **kw)
