"""jg.modes: closed forms of a disk rotor on bearings (with the gyroscopic splitting at speed),
energy fractions of the coupled gearbox, whirl labels, xarray, Campbell crossings, bad input."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.fe.beam import section_properties, shear_coefficient
from jaxgear.fe.condense import guyan
from jaxgear.fe.shaft import condense_shaft, shaft_fe
from jaxgear.modes import gyroscopic_modes, whirl_measure
from jaxgear.units import RPM

E, NU = 2.1e11, 0.3
G_MOD = E / (2 * (1 + NU))


def _rotor_on_bearings(k_b):
    """A rigid disk at mid-span of a nearly massless shaft on two radial bearings of stiffness
    k_b (to ground), condensed to the disk DOFs (ux, uy, uz, θx, θy)."""
    L, d = 0.2, 0.03
    m, Id, Ip = 5.0, 0.02, 0.04
    fe = shaft_fe([(L, d, 0.0)], E, NU, 1e-3, required_z=[L / 2], max_element_length=L / 10)
    sub = condense_shaft(fe, [("b1", "bearing", 0.0), ("disk", "gear_mesh", L / 2),
                              ("b2", "bearing", L)], [("wheel", L / 2, m, Id, Ip)], name="rotor")
    K, M, G = (np.asarray(x) for x in (sub.K, sub.M, sub.G))
    K = K.copy()
    for i in (0, 1, 12, 13):  # the radial bearings: ux, uy of b1 and b2
        K[i, i] += k_b
    fixed = [2, 11]  # b1 axial (locating bearing), disk θz (torsion not of interest)
    free = np.setdiff1d(np.arange(18), fixed)
    Kf, Mf, Gf = (X[np.ix_(free, free)] for X in (K, M, G))
    disk = [int(np.flatnonzero(free == i)[0]) for i in (6, 7, 8, 9, 10)]
    T = guyan(Kf, disk)
    A, I, _ = section_properties(d)
    kGA = shear_coefficient(NU, d) * G_MOD * A
    k_t = 1.0 / (L**3 / (48 * E * I) + L / (4 * kGA))
    k_th = 12 * E * I / L / (1 + 12 * E * I / (kGA * L**2))
    # bearings in series with the shaft: the reactions F/2 at each bearing, or ±M/L
    k_T = 1.0 / (1.0 / k_t + 1.0 / (2 * k_b))
    k_TH = 1.0 / (1.0 / k_th + 2.0 / (k_b * L**2))
    f_ax = np.sqrt(2 * E * A / L / m) / (2 * np.pi)
    return (T.T @ Kf @ T, T.T @ Mf @ T, T.T @ Gf @ T), (m, Id, Ip, k_T, k_TH, f_ax)


@pytest.mark.parametrize("Omega", [0.0, 1500.0])
def test_disk_rotor_on_bearings_matches_closed_forms_and_whirl_split(Omega):
    """Translation √(k_T/m), tilt (±IpΩ + √((IpΩ)² + 4 Id k_Θ))/(2 Id) (forward +, backward −),
    with the bearing compliance in series with the shaft's; labels from the whirl measure."""
    (K, M, G), (m, Id, Ip, k_T, k_TH, f_ax) = _rotor_on_bearings(k_b=2e8)
    w, X = gyroscopic_modes(M, K, Omega * G)
    f = w / (2 * np.pi)
    s = np.sqrt((Ip * Omega) ** 2 + 4 * Id * k_TH)
    f_tf = (Ip * Omega + s) / (2 * Id) / (2 * np.pi)
    f_tb = (-Ip * Omega + s) / (2 * Id) / (2 * np.pi)
    f_tr = np.sqrt(k_T / m) / (2 * np.pi)
    np.testing.assert_allclose(f, np.sort([f_tr, f_tr, f_tb, f_tf, f_ax]), rtol=1e-5)
    wm = whirl_measure(X, [0, 3], [1, 4], spin=Omega)
    if Omega == 0.0:
        assert np.all(wm == 0.0)
        return
    assert f_tf - f_tb > 0.05 * f_tb  # a large, resolved splitting
    i_tf = int(np.argmin(np.abs(f - f_tf)))
    i_tb = int(np.argmin(np.abs(f - f_tb)))
    assert wm[i_tf] > 0.99 and wm[i_tb] < -0.99  # circular forward / backward tilt whirl
    # the translational pair (gyroscopically uncoupled here) splits into ±circular orbits too
    tr = np.flatnonzero(np.abs(f - f_tr) < 1e-6 * f_tr)
    assert sorted(np.sign(wm[tr])) == [-1.0, 1.0]
    # reversing the spin swaps the labels
    assert whirl_measure(X, [0, 3], [1, 4], spin=-Omega)[i_tf] < -0.99


@pytest.fixture(scope="module")
def agb_modes(agb_coarse):
    _, model = agb_coarse
    return model, jg.modes(model, max_frequency=12000.0)


@pytest.mark.slow
def test_gearbox_energy_fractions_sum_to_one_and_balance(agb_modes):
    model, md = agb_modes
    assert len(md) >= 8
    assert np.all(np.diff(md.frequency) >= 0) and md.frequency[0] > 0
    np.testing.assert_allclose(md.strain_fraction.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(md.kinetic_fraction.sum(axis=1), 1.0, atol=1e-12)
    names = [b.name for b in model.bearings]
    assert set(md.parts) == {"shaft:" + model.substructures[0].name,
                             "shaft:" + model.substructures[1].name, "casing", "mesh",
                             "load_coupling", *(f"bearing:{n}" for n in names)}
    j_b = [md.parts.index(f"bearing:{n}") for n in names]
    assert np.all(md.kinetic_fraction[:, j_b] == 0.0)  # massless parts
    assert np.all(md.kinetic_fraction >= -1e-12)
    # completeness of the parts: each mode satisfies x^H(K − ω²M + iωG)x = 0, so the total
    # strain energy minus the kinetic energy equals ω/2 Im(x^H G x) (zero without spin)
    X = md.shapes
    w = 2 * np.pi * md.frequency
    M = np.asarray(model.mass_matrix())
    Gs = np.zeros_like(M)
    for i in range(2):
        s, o = model.substructures[i], model.offsets[i]
        Gs[o:o + s.n_dof, o:o + s.n_dof] = float(model.spin[i]) * np.asarray(s.G)
    kin = 0.5 * w**2 * np.real(np.einsum("ik,ij,jk->k", X.conj(), M, X))
    g = np.imag(np.einsum("ik,ij,jk->k", X.conj(), Gs, X))
    # the strain energy from the parts, rebuilt from the fractions and the balance
    strain_from_balance = kin + 0.5 * w * g
    # the mesh part alone, recomputed from the tangent of the static mesh force
    q_s = jg.static_equilibrium(model, jg.LevelFlight())
    md_i = np.asarray(model.mesh_dofs)
    import jax

    Km = -np.asarray(jax.jacfwd(model.mesh.static_force)(q_s[md_i]))
    Xm = X[md_i]
    e_mesh = 0.5 * np.real(np.einsum("ik,ij,jk->k", Xm.conj(), 0.5 * (Km + Km.T), Xm))
    j_m = md.parts.index("mesh")
    np.testing.assert_allclose(md.strain_fraction[:, j_m], e_mesh / strain_from_balance,
                               rtol=1e-5, atol=1e-9)
    # a mesh mode exists: a mode that stores most of its strain energy in the mesh spring
    assert np.max(md.strain_fraction[:, j_m]) > 0.3


@pytest.mark.slow
def test_gearbox_modes_follow_speed_and_label_whirl(agb_modes):
    model, md = agb_modes
    ds = md.to_xarray()
    assert ds["frequency"].attrs["units"] == "Hz"
    assert ds.sizes["mode"] == len(md) and ds.sizes["part"] == len(md.parts)
    assert ds.attrs["speed_rpm"] == pytest.approx(float(model.speed) / RPM)
    assert set(md.whirl_label) <= {"forward", "backward", "-"}
    fast = jg.modes(model, 4 * float(model.speed), max_frequency=12000.0)
    assert fast.speed == pytest.approx(4 * float(model.speed))
    # gyroscopic stiffening of forward and softening of backward modes: a forward-labelled
    # mode never moves down with speed, a backward one never up (matched by nearest frequency)
    for i, lab in enumerate(fast.whirl_label):
        j = int(np.argmin(np.abs(md.frequency - fast.frequency[i])))
        if lab == "forward" and md.whirl_label[j] == "forward":
            assert fast.frequency[i] >= md.frequency[j] * (1 - 1e-3)
        if lab == "backward" and md.whirl_label[j] == "backward":
            assert fast.frequency[i] <= md.frequency[j] * (1 + 1e-3)


@pytest.mark.slow
def test_campbell_marks_the_mesh_order_crossings(agb_coarse):
    _, model = agb_coarse
    rpm = np.array([500.0, 3000.0, 6000.0])
    cd = jg.campbell_data(model, rpm, max_frequency=3000.0)
    assert cd.frequency.shape[0] == 3
    mesh = [c for c in cd.crossings if c[0] == "1x mesh"]
    assert mesh
    z1 = model.teeth[0]
    for name, j, r, f in cd.crossings:
        assert rpm[0] <= r <= rpm[-1]
        assert f == pytest.approx(cd.orders[name] * r)
    # each crossing lies between the mode's frequencies at the neighbouring speeds
    for name, j, r, f in mesh:
        i = int(np.searchsorted(rpm, r)) - 1
        lo, hi = sorted(cd.frequency[i:i + 2, j])
        assert lo <= f <= hi
        assert cd.orders[name] == pytest.approx(z1 / 60.0)
    fig = jg.campbell(model, rpm, data=cd)
    assert fig.axes[0].get_xlabel() == "input speed [r/min]"


@pytest.mark.slow
def test_bad_input_names_the_field(agb_coarse):
    _, model = agb_coarse
    for bad in (0.0, -10.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="modes: speed="):
            jg.modes(model, bad)
    with pytest.raises(ValueError, match="rpm is empty"):
        jg.campbell_data(model, [])
    with pytest.raises(ValueError, match="rpm=-100"):
        jg.campbell_data(model, [-100.0, 100.0])
    with pytest.raises(ValueError, match="rpm=nan"):
        jg.campbell_data(model, [float("nan")])


@pytest.mark.slow
def test_cli_modes_writes_table_and_figures(tmp_path, capsys):
    import csv

    from jaxgear.cli import main

    out = tmp_path / "m"
    assert main(["modes", "agb_linear", "--mesh-size", "40", "--max-frequency", "3000",
                 "--campbell", "500:6000:1100", "--out", str(out), "--quiet"]) == 0
    assert {"modes.csv", "modes.nc", "campbell.png", "mode_energy.png"} <= {
        p.name for p in out.iterdir()}
    with open(out / "modes.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    head, units = rows[0], rows[1]
    assert head[:3] == ["mode", "frequency_Hz", "whirl"]
    assert units[1] == "Hz"
    f = [float(r[1]) for r in rows[2:]]
    assert f == sorted(f) and 0 < f[0] and f[-1] <= 3000.0
    strain = [i for i, h in enumerate(head) if h.startswith("strain_") and h != "strain_dominant"]
    for r in rows[2:]:
        assert sum(float(r[i]) for i in strain) == pytest.approx(1.0, abs=1e-9)
    assert "frequency_Hz" not in capsys.readouterr().err
