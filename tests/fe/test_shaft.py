"""Stepped-shaft FE model and its condensation: frequencies, gyroscopics, mass properties, loads."""

import time

import numpy as np
import pytest

from jaxgear.fe.beam import section_properties, shear_coefficient
from jaxgear.fe.condense import guyan, rigid_body_vectors
from jaxgear.fe.shaft import condense_shaft, shaft_fe
from jaxgear.substructure import ReducedSubstructure

E, NU, RHO = 2.1e11, 0.3, 7850.0
G_MOD = E / (2 * (1 + NU))


def _dense(A):
    return A.toarray()


def _eig_hz(K, M):
    import scipy.linalg

    lam = scipy.linalg.eigh(K, M, eigvals_only=True)
    return np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)


def _plane_dofs(fe, comps):
    return (6 * np.arange(fe.n_nodes)[:, None] + np.asarray(comps)[None, :]).ravel()


def _ss_bending_hz(fe, n=3):
    """Simply supported (uy = 0 at both ends) y–z bending: DOFs uy, θx only."""
    d = _plane_dofs(fe, [1, 3])
    d = d[(d != 1) & (d != 6 * (fe.n_nodes - 1) + 1)]
    K, M = _dense(fe.K)[np.ix_(d, d)], _dense(fe.M)[np.ix_(d, d)]
    return _eig_hz(K, M)[:n]


def _timoshenko_ss_hz(n_mode, L, d_o, d_i=0.0):
    """Exact simply supported Timoshenko frequency (lower branch) for w = sin(kz), k = nπ/L.

    det[[κGAk² − ρAω², −κGAk], [−κGAk, EIk² + κGA − ρIω²]] = 0.
    """
    A, I, _ = section_properties(d_o, d_i)
    kGA = shear_coefficient(NU, d_o, d_i) * G_MOD * A
    k = n_mode * np.pi / L
    a = RHO * A * RHO * I
    b = -(RHO * A * (E * I * k**2 + kGA) + RHO * I * kGA * k**2)
    c = kGA * E * I * k**4
    s = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    return np.sqrt(s) / (2 * np.pi)


def _eb_ss_hz(n_mode, L, d_o, d_i=0.0):
    A, I, _ = section_properties(d_o, d_i)
    return (n_mode * np.pi / L) ** 2 * np.sqrt(E * I / (RHO * A)) / (2 * np.pi)


# ---------------------------------------------------------------- mesh


def test_mesh_nodes_at_boundaries_and_required_z():
    segs = [(0.05, 0.04, 0.0), (0.1, 0.06, 0.02), (0.035, 0.03, 0.0)]
    req = [0.02, 0.05 + 1e-12, 0.17]
    fe = shaft_fe(segs, E, NU, RHO, required_z=req, max_element_length=0.012)
    for zb in [0.0, 0.05, 0.15, 0.185] + req:
        assert np.min(np.abs(fe.z - zb)) <= 1e-9
    assert np.all(np.diff(fe.z) > 0) and np.max(np.diff(fe.z)) <= 0.012 + 1e-15
    assert fe.z[-1] == pytest.approx(0.185, abs=1e-15)
    assert fe.K.shape == fe.M.shape == fe.G.shape == (6 * fe.n_nodes,) * 2
    # the near-duplicate 0.05 + 1e-12 merged with the boundary
    assert np.sum(np.abs(fe.z - 0.05) < 1e-9) == 1
    # each element inside one segment, with that segment's section
    mid = 0.5 * (fe.z[1:] + fe.z[:-1])
    np.testing.assert_array_equal(fe.element_segment, np.searchsorted([0.05, 0.15], mid))


def test_200_elements_build_fast():
    t0 = time.perf_counter()
    fe = shaft_fe([(0.3, 0.05, 0.02), (0.3, 0.04, 0.0)], E, NU, RHO, max_element_length=0.003)
    dt = time.perf_counter() - t0
    assert fe.n_elements == 200
    assert dt < 1.0, f"200-element shaft took {dt:.3f} s"


def test_assembled_model_is_free_with_six_rigid_modes():
    fe = shaft_fe([(0.1, 0.05, 0.0), (0.2, 0.03, 0.01)], E, NU, RHO, max_element_length=0.02)
    K, M, G = _dense(fe.K), _dense(fe.M), _dense(fe.G)
    R = rigid_body_vectors(np.column_stack([0 * fe.z, 0 * fe.z, fe.z]))
    assert np.max(np.abs(K @ R)) < 1e-10 * np.max(np.abs(K)) * np.max(np.abs(R))
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-14 * np.max(np.abs(K)))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.max(np.abs(M)))
    np.testing.assert_array_equal(G, -G.T)


# ---------------------------------------------------------------- frequencies


def test_ss_bending_slender_matches_euler_bernoulli():
    """L/d = 80: within 0.5 % of Euler–Bernoulli (nπ/L)²√(EI/ρA); against the exact
    Timoshenko solution the discretisation error falls as ≈ h⁴ (cubic interpolation)."""
    L, d = 1.0, 0.0125
    eb = np.array([_eb_ss_hz(n, L, d) for n in (1, 2, 3)])
    exact = np.array([_timoshenko_ss_hz(n, L, d) for n in (1, 2, 3)])
    n_els = np.array([4, 8, 16, 32])
    f = np.array(
        [
            _ss_bending_hz(shaft_fe([(L, d, 0.0)], E, NU, RHO, max_element_length=L / n))
            for n in n_els
        ]
    )
    assert np.all(np.abs(f[-1] / eb - 1) < 0.005), f[-1] / eb - 1
    errs = np.abs(f / exact - 1)
    assert np.all(errs[-1] < 1e-4), errs[-1]
    assert np.all(np.diff(errs, axis=0) < 0), errs
    slope = np.polyfit(np.log(n_els), np.log(errs[:, 2]), 1)[0]
    assert slope < -3.0, slope


def test_ss_bending_stubby_matches_timoshenko_and_converges():
    """L/d = 5 hollow shaft: exact Timoshenko SS frequencies within 0.5 %, where
    Euler–Bernoulli is off by > 10 % in mode 3; shear-dominated, the error falls as ≈ h²."""
    L, d_o, d_i = 0.25, 0.05, 0.02
    exact = np.array([_timoshenko_ss_hz(n, L, d_o, d_i) for n in (1, 2, 3)])
    eb = np.array([_eb_ss_hz(n, L, d_o, d_i) for n in (1, 2, 3)])
    assert abs(eb[2] / exact[2] - 1) > 0.10  # shear and rotary inertia matter here
    n_els = np.array([6, 12, 24, 48])
    errs = []
    for n_el in n_els:
        fe = shaft_fe([(L, d_o, d_i)], E, NU, RHO, max_element_length=L / n_el)
        errs.append(np.abs(_ss_bending_hz(fe) / exact - 1))
    errs = np.array(errs)
    assert np.all(errs[-2] < 0.005), errs[-2]  # 24 elements already
    assert np.all(errs[-1] < 0.001), errs[-1]
    assert np.all(np.diff(errs, axis=0) < 0), errs
    slope = np.polyfit(np.log(n_els), np.log(errs[:, 2]), 1)[0]
    assert -2.3 < slope < -1.8, slope


def test_axial_fixed_free_and_torsion_free_free_converge():
    L, d_o, d_i = 0.5, 0.04, 0.01
    c_a, c_t = np.sqrt(E / RHO), np.sqrt(G_MOD / RHO)
    n = np.arange(1, 4)
    f_axial = (2 * n - 1) * np.pi / (2 * L) * c_a / (2 * np.pi)
    f_tors = n * np.pi / L * c_t / (2 * np.pi)
    errs_a, errs_t = [], []
    for n_el in (10, 20, 40, 80):
        fe = shaft_fe([(L, d_o, d_i)], E, NU, RHO, max_element_length=L / n_el)
        K, M = _dense(fe.K), _dense(fe.M)
        da = _plane_dofs(fe, [2])[1:]  # uz, fixed at z = 0
        fa = _eig_hz(K[np.ix_(da, da)], M[np.ix_(da, da)])[:3]
        dt = _plane_dofs(fe, [5])  # θz, free-free (first eigenvalue is the rigid rotation)
        ft = _eig_hz(K[np.ix_(dt, dt)], M[np.ix_(dt, dt)])
        assert ft[0] < 1e-6 * ft[1]
        errs_a.append(np.abs(fa / f_axial - 1))
        errs_t.append(np.abs(ft[1:4] / f_tors - 1))
    errs_a, errs_t = np.array(errs_a), np.array(errs_t)
    assert np.all(errs_a[-1] < 0.005) and np.all(errs_t[-1] < 0.005)
    assert np.all(np.diff(errs_a, axis=0) < 0) and np.all(np.diff(errs_t, axis=0) < 0)
    # linear elements with consistent mass: error ∝ h²
    for errs in (errs_a, errs_t):
        slope = np.polyfit(np.log([10, 20, 40, 80]), np.log(errs[:, 2]), 1)[0]
        assert -2.2 < slope < -1.8, slope


# ---------------------------------------------------------------- gyroscopics


def _whirl(M, K, G, Omega, probe_x, probe_y):
    """Positive whirl frequencies (Hz) split into forward and backward, ascending."""
    import scipy.linalg

    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -Omega * G]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam, V = scipy.linalg.eig(A, B)
    keep = np.isfinite(lam) & (lam.imag > 1e-6)
    lam, V = lam[keep], V[:, keep]
    # forward whirl (with the spin, +z): ux = cos ωt, uy = sin ωt, i.e. v_y = −i v_x, so
    # Im(conj(v_x) v_y) < 0 for the (ux, uy) and (θx, θy) pairs alike.
    sense = np.sum(np.imag(np.conj(V[probe_x]) * V[probe_y]), axis=0)
    fwd = sense < 0
    w = lam.imag / (2 * np.pi)
    return np.sort(w[fwd]), np.sort(w[~fwd])


def test_spinning_ss_shaft_whirl_matches_timoshenko_closed_form():
    """Distributed gyroscopics: SS spinning Timoshenko shaft, r = ux + i uy ∝ e^{iωt}.

    (κGAk² − ρAω²)(EIk² + κGA − ρIω² ± ρJΩω) − (κGAk)² = 0, + forward, − backward.
    """
    L, d = 0.3, 0.06
    A, I, J = section_properties(d)
    kGA = shear_coefficient(NU, d) * G_MOD * A
    k = np.pi / L
    Omega = 3000.0  # rad/s

    def lowest(sign):
        # polynomial in ω: (c0 − ρAω²)(c1 − ρIω² + sign ρJΩ ω) − (κGAk)²
        p1 = np.array([-RHO * A, 0.0, kGA * k**2])
        p2 = np.array([-RHO * I, sign * RHO * J * Omega, E * I * k**2 + kGA])
        r = np.roots(np.polysub(np.polymul(p1, p2), [(kGA * k) ** 2]))
        r = r[(np.abs(r.imag) < 1e-9 * np.abs(r)) & (r.real > 0)].real
        return np.min(r) / (2 * np.pi)

    fe = shaft_fe([(L, d, 0.0)], E, NU, RHO, max_element_length=L / 24)
    d4 = _plane_dofs(fe, [0, 1, 3, 4])
    last = 6 * (fe.n_nodes - 1)
    d4 = d4[~np.isin(d4, [0, 1, last, last + 1])]
    sub = np.ix_(d4, d4)
    px = np.concatenate([np.flatnonzero(d4 % 6 == 0), np.flatnonzero(d4 % 6 == 3)])
    py = np.concatenate([np.flatnonzero(d4 % 6 == 1), np.flatnonzero(d4 % 6 == 4)])
    assert np.array_equal(d4[px[: px.size // 2]] + 1, d4[py[: py.size // 2]])
    fwd, bwd = _whirl(_dense(fe.M)[sub], _dense(fe.K)[sub], _dense(fe.G)[sub], Omega, px, py)
    assert fwd[0] > bwd[0]
    assert fwd[0] == pytest.approx(lowest(+1), rel=1e-4)
    assert bwd[0] == pytest.approx(lowest(-1), rel=1e-4)
    # the splitting itself is resolved (not just the mean frequency)
    split_fe, split = fwd[0] - bwd[0], lowest(+1) - lowest(-1)
    assert split_fe == pytest.approx(split, rel=2e-3)


def _disk_rotor(Omegas):
    """Rigid disk at mid-span of a nearly massless, simply supported shaft, condensed."""
    L, d = 0.2, 0.03
    m, Id, Ip = 5.0, 0.02, 0.04
    fe = shaft_fe([(L, d, 0.0)], E, NU, 1e-3, required_z=[L / 2], max_element_length=L / 10)
    sub = condense_shaft(
        fe,
        [("b1", "bearing", 0.0), ("disk", "gear_mesh", L / 2), ("b2", "bearing", L)],
        [("wheel", L / 2, m, Id, Ip)],
        name="rotor",
    )
    K, M = np.asarray(sub.K), np.asarray(sub.M)
    G = np.asarray(sub.G)
    # supports: b1 ux uy uz, b2 ux uy; disk θz fixed (rigid torsion is not of interest)
    fixed = [0, 1, 2, 12, 13, 11]
    free = np.setdiff1d(np.arange(18), fixed)
    Kf, Mf, Gf = (X[np.ix_(free, free)] for X in (K, M, G))
    # eliminate the massless bearing rotations and b2's axial DOF statically (Guyan)
    disk = [int(np.flatnonzero(free == i)[0]) for i in (6, 7, 8, 9, 10)]
    T = guyan(Kf, disk)
    Kd, Md, Gd = (T.T @ X @ T for X in (Kf, Mf, Gf))
    A, I, _ = section_properties(d)
    kGA = shear_coefficient(NU, d) * G_MOD * A
    k_t = 1.0 / (L**3 / (48 * E * I) + L / (4 * kGA))
    k_th = 12 * E * I / L / (1 + 12 * E * I / (kGA * L**2))
    out = []
    for Om in Omegas:
        fwd, bwd = _whirl(Md, Kd, Gd, Om, [0, 3], [1, 4])
        s = np.sqrt((Ip * Om) ** 2 + 4 * Id * k_th)
        f_tilt_f = (Ip * Om + s) / (2 * Id) / (2 * np.pi)
        f_tilt_b = (-Ip * Om + s) / (2 * Id) / (2 * np.pi)
        f_trans = np.sqrt(k_t / m) / (2 * np.pi)
        f_ax = np.sqrt(2 * E * A / L / m) / (2 * np.pi)
        out.append((fwd, bwd, f_tilt_f, f_tilt_b, f_trans, f_ax))
    return out


def test_disk_whirl_splitting_matches_rigid_disk_closed_form():
    """Forward/backward tilt whirl of a rigid disk on an elastic (shaft) support:

    ω_{f,b} = (±IpΩ + √((IpΩ)² + 4 Id k_θ)) / (2 Id), k_θ = 12EI / (L(1 + Φ)), Φ = 12EI/(κGAL²);
    translation ω = √(k_t/m) with 1/k_t = L³/48EI + L/4κGA, independent of Ω.
    """
    for Om, (fwd, bwd, ftf, ftb, ftr, fax) in zip(
        [0.0, 800.0, 4000.0], _disk_rotor([0.0, 800.0, 4000.0])
    ):
        allf = np.sort(np.concatenate([fwd, bwd]))
        # axial mode (no whirl direction), the translational pair and the tilt pair
        np.testing.assert_allclose(allf, np.sort([fax, ftr, ftr, ftf, ftb]), rtol=1e-5)
        if Om > 0:
            # the axial mode has zero whirl sense and may land in either set
            fwd = fwd[np.abs(fwd - fax) > 1e-3 * fax]
            bwd = bwd[np.abs(bwd - fax) > 1e-3 * fax]
            np.testing.assert_allclose(fwd, np.sort([ftr, ftf]), rtol=1e-5)
            np.testing.assert_allclose(bwd, np.sort([ftr, ftb]), rtol=1e-5)
            assert ftf - ftb > 0.05 * ftb  # the splitting is large and resolved


# ---------------------------------------------------------------- condensed properties

SEGS = [(0.04, 0.045, 0.0), (0.12, 0.06, 0.025), (0.06, 0.035, 0.0)]
ORIGIN = (0.176, -0.03, 0.02)
NODES = [
    ("b1", "bearing", 0.02),
    ("in", "power_input", 0.0),
    ("gear", "gear_mesh", 0.10),
    ("f1", "geometric_feature", 0.16),
    ("b2", "bearing", 0.20),
]
DISKS = [("pinion", 0.10, 2.3, 4.1e-3, 7.5e-3), ("coupling", 0.07, 0.4, 2e-4, 3e-4)]  # 0.07: slave


def _shaft(n_modes=0):
    zs = [z for *_, z in NODES] + [z for _, z, *_ in DISKS]
    fe = shaft_fe(SEGS, E, NU, RHO, required_z=zs, max_element_length=0.01)
    return fe, condense_shaft(fe, NODES, DISKS, name="pinion_shaft", origin=ORIGIN, n_modes=n_modes)


def _physical_rigid_mass():
    """6×6 rigid-body mass matrix about the body origin from the geometry (cylinders + disks)."""
    bodies = []  # (m, c, I_c)
    z0 = 0.0
    for L, do, di in SEGS:
        ro2, ri2 = (do / 2) ** 2, (di / 2) ** 2
        m = RHO * np.pi * (ro2 - ri2) * L
        Ixx = m * ((ro2 + ri2) / 4 + L**2 / 12)
        bodies.append(
            (
                m,
                np.array([ORIGIN[0], ORIGIN[1], ORIGIN[2] + z0 + L / 2]),
                np.diag([Ixx, Ixx, m * (ro2 + ri2) / 2]),
            )
        )
        z0 += L
    for _, z, m, Id, Ip in DISKS:
        bodies.append((m, np.array([ORIGIN[0], ORIGIN[1], ORIGIN[2] + z]), np.diag([Id, Id, Ip])))
    Mrb = np.zeros((6, 6))
    for m, c, Ic in bodies:
        cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        Mrb[:3, :3] += m * np.eye(3)
        Mrb[:3, 3:] += -m * cx
        Mrb[3:, :3] += m * cx
        Mrb[3:, 3:] += Ic + m * cx.T @ cx
    m_tot = sum(b[0] for b in bodies)
    c_tot = sum(b[0] * b[1] for b in bodies) / m_tot
    return Mrb, m_tot, c_tot


@pytest.mark.parametrize("n_modes", [0, 4])
def test_condensed_fields_and_mass_properties(n_modes):
    _, sub = _shaft(n_modes)
    assert isinstance(sub, ReducedSubstructure)
    n = 6 * len(NODES) + n_modes
    assert sub.K.shape == sub.M_base.shape == sub.G_base.shape == (n, n)
    assert sub.Mt.shape == sub.Md.shape == sub.Mp.shape == sub.Gp.shape == (2, n, n)
    assert sub.L_base.shape == (n, 6) and sub.Lt.shape == (2, n, 6)
    assert sub.K.dtype == np.float64 and not sub.grounded and float(sub.density_scale) == 1.0
    assert sub.node_names == tuple(nm for nm, *_ in NODES) and sub.n_modes == n_modes
    np.testing.assert_allclose(
        sub.node_positions, [[ORIGIN[0], ORIGIN[1], ORIGIN[2] + z] for *_, z in NODES], rtol=1e-15
    )
    np.testing.assert_allclose(sub.disk_mass, [2.3, 0.4])
    G = np.asarray(sub.G)
    np.testing.assert_array_equal(G, -G.T)

    Rs = np.zeros((n, 6))
    Rs[: 6 * len(NODES)] = rigid_body_vectors(np.asarray(sub.node_positions))
    Mrb, m_tot, c_tot = _physical_rigid_mass()
    M = np.asarray(sub.M)
    np.testing.assert_allclose(Rs.T @ M @ Rs, Mrb, rtol=0, atol=1e-10 * np.max(np.abs(Mrb)))
    # mass and centre of mass from the body-load matrix L
    RL = Rs.T @ np.asarray(sub.L)
    assert RL[0, 0] == pytest.approx(m_tot, rel=1e-10)
    # first moments: R_xᵀ M R_ry = m c_z, R_yᵀ M R_rz = m c_x, R_zᵀ M R_rx = m c_y
    c = np.array([RL[1, 5], RL[2, 3], RL[0, 4]]) / RL[0, 0]
    np.testing.assert_allclose(c, c_tot, rtol=1e-10)


@pytest.mark.parametrize("n_modes", [0, 3])
def test_body_load_equals_condensed_mass_times_rigid_vectors_for_free_shaft(n_modes):
    """T contains the rigid motions (K R = 0), so Tᵀ M_full R_full = M* R* exactly."""
    _, sub = _shaft(n_modes)
    n = sub.n_dof
    Rs = np.zeros((n, 6))
    Rs[: 6 * len(NODES)] = rigid_body_vectors(np.asarray(sub.node_positions))
    scale = np.max(np.abs(np.asarray(sub.L_base)))
    np.testing.assert_allclose(sub.L_base, np.asarray(sub.M_base) @ Rs, rtol=0, atol=1e-10 * scale)
    for d in range(2):
        np.testing.assert_allclose(sub.Lt[d], np.asarray(sub.Mt[d]) @ Rs, rtol=0, atol=1e-10)
    # the rigid motions are zero-energy in the condensed model too
    assert np.max(np.abs(np.asarray(sub.K) @ Rs)) < 1e-8 * np.max(np.abs(np.asarray(sub.K)))


@pytest.mark.parametrize("n_modes", [0, 3])
def test_grounded_shaft_static_body_load_is_exact(n_modes):
    """Shaft held at condensation nodes (b1: ux uy uz θz, b2: ux uy) under a uniform body
    acceleration: the condensed problem K*_ff X_f = −L_f a gives the full model's master
    displacements and support reactions to round-off (Guyan is exact for static loads
    condensed as Tᵀ F, docs/shafts.md#guyan-condensation)."""
    fe, sub = _shaft(n_modes)
    a = np.array([3.0 * 9.81, -9.81, 0.5 * 9.81, 0.0, 0.0, 40.0])  # rigid base acceleration
    # full model: shaft material plus disks as rigid bodies
    M_full = _dense(fe.M)
    for _, z, m, Id, Ip in DISKS:
        j = fe.node_index(z)
        M_full[6 * j : 6 * j + 3, 6 * j : 6 * j + 3] += m * np.eye(3)
        M_full[6 * j + 3, 6 * j + 3] += Id
        M_full[6 * j + 4, 6 * j + 4] += Id
        M_full[6 * j + 5, 6 * j + 5] += Ip
    pos = np.column_stack(
        [np.full(fe.n_nodes, ORIGIN[0]), np.full(fe.n_nodes, ORIGIN[1]), ORIGIN[2] + fe.z]
    )
    R_full = rigid_body_vectors(pos)
    F_full = -M_full @ (R_full @ a)
    # the disks' rotary inertias only load the rotational DOFs under angular acceleration;
    # L carries translational disk mass only, so load the full model the same way for the
    # exactness check and check the rotary part separately below.
    F_rot = np.zeros_like(F_full)
    for _, z, m, Id, Ip in DISKS:
        j = fe.node_index(z)
        F_rot[6 * j + 3 : 6 * j + 6] = -np.array([Id, Id, Ip]) * a[3:]
    F_full_L = F_full - F_rot

    b1, b2 = fe.node_index(0.02), fe.node_index(0.20)
    fixed_fe = [6 * b1 + 0, 6 * b1 + 1, 6 * b1 + 2, 6 * b1 + 5, 6 * b2 + 0, 6 * b2 + 1]
    free_fe = np.setdiff1d(np.arange(fe.n_dof), fixed_fe)
    K_full = _dense(fe.K)
    u = np.zeros(fe.n_dof)
    u[free_fe] = np.linalg.solve(K_full[np.ix_(free_fe, free_fe)], F_full_L[free_fe])
    reac_full = (K_full @ u - F_full_L)[fixed_fe]

    K, L = np.asarray(sub.K), np.asarray(sub.L)
    ib1, ib2 = sub.node_index("b1"), sub.node_index("b2")
    fixed = [6 * ib1 + 0, 6 * ib1 + 1, 6 * ib1 + 2, 6 * ib1 + 5, 6 * ib2 + 0, 6 * ib2 + 1]
    free = np.setdiff1d(np.arange(sub.n_dof), fixed)
    F = -L @ a
    X = np.zeros(sub.n_dof)
    X[free] = np.linalg.solve(K[np.ix_(free, free)], F[free])
    reac = (K @ X - F)[fixed]

    for i, (nm, _, z) in enumerate(NODES):
        j = fe.node_index(z)
        np.testing.assert_allclose(
            X[6 * i : 6 * i + 6], u[6 * j : 6 * j + 6], rtol=0, atol=1e-10 * np.max(np.abs(u))
        )
    np.testing.assert_allclose(reac, reac_full, rtol=0, atol=1e-10 * np.max(np.abs(reac_full)))
    # the support reactions balance the total inertial load (statics by hand)
    Mrb, _, _ = _physical_rigid_mass()
    F_rb = Mrb @ a  # total inertial force: m a_t + α × (m c)
    assert np.sum(reac[[0, 4]]) == pytest.approx(F_rb[0], rel=1e-9)
    assert np.sum(reac[[1, 5]]) == pytest.approx(F_rb[1], rel=1e-9)
    assert reac[2] == pytest.approx(F_rb[2], rel=1e-9)
    # the rotary-inertia load that L does not carry is M*R* − L (rotational rows of disks)
    Rs = np.zeros((sub.n_dof, 6))
    Rs[: 6 * len(NODES)] = rigid_body_vectors(np.asarray(sub.node_positions))
    T_like = np.asarray(sub.M) @ Rs - L  # = Σ_d (Id Md + Ip Mp) R*
    expected = sum(
        np.asarray(Id * sub.Md[k] + Ip * sub.Mp[k]) @ Rs
        for k, (_, _, _, Id, Ip) in enumerate(DISKS)
    )
    np.testing.assert_allclose(T_like, expected, rtol=0, atol=1e-10 * np.max(np.abs(expected)))


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "segments, match",
    [
        ([], "segments is empty"),
        ([(0.1, 0.04, 0.0), (0.0, 0.04, 0.0)], "shaft segment 1: length=0.0 m must be positive"),
        ([(-0.1, 0.04, 0.0)], "shaft segment 0: length=-0.1 m"),
        ([(0.1, 0.0, 0.0)], "shaft segment 0: d_outer=0.0 m must be positive"),
        ([(0.1, -0.04, 0.0)], "shaft segment 0: d_outer=-0.04 m"),
        ([(0.1, 0.04, 0.0), (0.1, 0.03, -0.01)], "shaft segment 1: d_inner=-0.01 m"),
        (
            [(0.1, 0.04, 0.0), (0.1, 0.04, 0.05)],
            "shaft segment 1: d_inner=0.05 m must be smaller than d_outer=0.04 m",
        ),
        ([(0.1, 0.04)], r"shaft segment 0: .* must be a \(length, d_outer, d_inner\) triple"),
    ],
)
def test_bad_segments(segments, match):
    with pytest.raises(ValueError, match=match):
        shaft_fe(segments, E, NU, RHO)


def test_bad_material_and_mesh_options():
    segs = [(0.1, 0.04, 0.0)]
    with pytest.raises(ValueError, match="E=-1.0 Pa"):
        shaft_fe(segs, -1.0, NU, RHO)
    with pytest.raises(ValueError, match="nu=0.6"):
        shaft_fe(segs, E, 0.6, RHO)
    with pytest.raises(ValueError, match="rho=0.0"):
        shaft_fe(segs, E, NU, 0.0)
    with pytest.raises(ValueError, match="max_element_length=0.0 m"):
        shaft_fe(segs, E, NU, RHO, max_element_length=0.0)
    with pytest.raises(ValueError, match=r"required_z\[1\]=0.15 m is outside the shaft"):
        shaft_fe(segs, E, NU, RHO, required_z=[0.05, 0.15])


def test_bad_nodes_and_disks():
    fe = shaft_fe([(0.1, 0.04, 0.0)], E, NU, RHO, max_element_length=0.05)
    good = [("b1", "bearing", 0.0), ("b2", "bearing", 0.1)]
    with pytest.raises(ValueError, match=r"nodes\[1\] 'b2': z=0.07 m is not an FE node"):
        condense_shaft(fe, [("b1", "bearing", 0.0), ("b2", "bearing", 0.07)], name="s")
    with pytest.raises(ValueError, match=r"nodes\[1\] 'b2': z=0.2 m is not an FE node"):
        condense_shaft(fe, [("b1", "bearing", 0.0), ("b2", "bearing", 0.2)], name="s")
    with pytest.raises(ValueError, match="unknown kind='journal'"):
        condense_shaft(fe, [("b1", "journal", 0.0)], name="s")
    with pytest.raises(ValueError, match="node_name='b1' is used twice"):
        condense_shaft(fe, [("b1", "bearing", 0.0), ("b1", "bearing", 0.1)], name="s")
    with pytest.raises(ValueError, match="same FE node as node 'b1'"):
        condense_shaft(fe, [("b1", "bearing", 0.0), ("x", "measurement", 0.0)], name="s")
    with pytest.raises(ValueError, match="disk 'gear': mass=-1.0 kg must be non-negative"):
        condense_shaft(fe, good, [("gear", 0.05, -1.0, 0.0, 0.0)], name="s")
    with pytest.raises(ValueError, match="disk 'gear': Ip=-0.001"):
        condense_shaft(fe, good, [("gear", 0.05, 1.0, 0.0, -1e-3)], name="s")
    with pytest.raises(ValueError, match="disk 'gear': z=0.03 m is not an FE node"):
        condense_shaft(fe, good, [("gear", 0.03, 1.0, 0.0, 0.0)], name="s")
    with pytest.raises(ValueError, match="n_modes=-1"):
        condense_shaft(fe, good, name="s", n_modes=-1)
    with pytest.raises(ValueError, match="nodes is empty"):
        condense_shaft(fe, [], name="s")


def test_accessory_gearbox_shafts_weigh_what_the_study_gives():
    # docs/reference-cases.md#a-accessory-gearbox-stage: driving / driven gear-shaft masses 5.6 kg and 28.7 kg; the condensed
    # models carry exactly that mass (translational rigid-body mass R*ᵀ M* R*)
    import jaxgear as jg
    from jaxgear._build import _build_shaft
    from jaxgear.fe.condense import rigid_body_vectors

    case = jg.cases.agb()
    for which, mass in (("driving", 5.6), ("driven", 28.7)):
        s = _build_shaft(case, which)
        R = rigid_body_vectors(np.asarray(s.node_positions))
        m_rb = R.T @ np.asarray(s.M) @ R
        np.testing.assert_allclose(np.diag(m_rb)[:3], mass, rtol=1e-10)
