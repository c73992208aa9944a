"""jg.modes and the Campbell lines on gear trains: a one-mesh train has the two-shaft model's
modes; an idler train's modes against a direct eigen-solve of its assembled matrices and the
rigid train turning on a soft load coupling (shape in the speed ratios by hand, frequency by
the Rayleigh quotient); energy fractions; whirl per shaft; labelled xarray; order lines
(docs/modes.md)."""

import dataclasses
from fractions import Fraction

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _train_fixtures import idler_train

import jaxgear as jg
from jaxgear import build_train
from jaxgear.gearbox import nonlinear_elements, nonlinear_force
from jaxgear.modes import (
    _parts,
    _train_order_lines,
    gyroscopic_matrix,
    gyroscopic_modes,
    order_lines,
)
from jaxgear.steady import _orders, _train_topology, speed_orders
from jaxgear.train import Train
from jaxgear.units import RPM

TEETH = (23, 41, 57)


@pytest.fixture(scope="module")
def idler():
    """The idler train (input → idler → output, rigid ground, ISO 6336 stiffness)."""
    return build_train(idler_train(teeth=TEETH, gammas=(0.0, 60.0)))


@pytest.fixture(scope="module")
def idler_modes(idler):
    return jg.modes(idler)


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


@pytest.mark.slow
def test_one_mesh_train_has_the_two_shaft_models_modes():
    case = jg.cases.centrifuge_rig_linear()
    case = dataclasses.replace(case, casing=jg.RigidCasing(), gear_pair=dataclasses.replace(
        case.gear_pair, stiffness_model="iso6336"))
    m0, m1 = jg.build(case), build_train(Train.from_case(case))
    w = 1.5 * float(m0.speed)  # at speed: gyroscopic splitting in both
    a, b = jg.modes(m0, w), jg.modes(m1, w)
    assert b.shaft_names == a.shaft_names == ("driving", "driven")
    assert _rel(a.frequency, b.frequency) <= 1e-9
    # the parts are the same but for the mesh's name (`mesh` of a pair, `mesh:<name>` of a train)
    assert [p.replace("mesh:mesh", "mesh") for p in b.parts] == list(a.parts)
    np.testing.assert_allclose(b.strain_fraction, a.strain_fraction, atol=1e-9)
    np.testing.assert_allclose(b.kinetic_fraction, a.kinetic_fraction, atol=1e-9)
    np.testing.assert_allclose(b.whirl, a.whirl, atol=1e-7)
    assert b.whirl_label == a.whirl_label and b.whirl_shaft == a.whirl_shaft
    assert set(a.whirl_label) >= {"forward", "backward"}


@pytest.mark.slow
def test_idler_train_modes_equal_a_direct_eigen_solve(idler, idler_modes):
    """K_t assembled here independently of the energy parts: the linear stiffness plus the
    Jacobian of every nonlinear element's static force (both meshes) at the static state."""
    md = idler_modes
    q_s = jg.static_equilibrium(idler, jg.LevelFlight())
    els = nonlinear_elements(idler)
    assert len(idler.meshes) == 2
    z = jnp.zeros_like(q_s)
    J = jax.jacfwd(lambda q: nonlinear_force(els, 0.0, q, z, static=True))(q_s)
    K = np.asarray(idler.stiffness_matrix()) - np.asarray(J)
    # the energy parts add up to it (every shaft, bearing and both meshes; nothing missing)
    _, Kp, Mp = _parts(idler, jg.LevelFlight())
    assert _rel(K, sum(Kp)) <= 1e-12
    assert _rel(idler.mass_matrix(), sum(Mp)) <= 1e-15
    w, _ = gyroscopic_modes(np.asarray(idler.mass_matrix()), K, gyroscopic_matrix(idler))
    # (the state-space eigen-solve turns the 1e-17 round-off between the two K into up to
    # 4e-7 on the nearly degenerate gyroscopic pairs: measured)
    np.testing.assert_allclose(w / (2 * np.pi), md.frequency, rtol=2e-6)
    # each shaft's gyroscopic matrix at its own speed: the idler turns backwards
    np.testing.assert_allclose(md.shaft_speed, float(idler.speed) * np.array(
        [1.0, -TEETH[0] / TEETH[1], TEETH[0] / TEETH[2]]), rtol=1e-14)


@pytest.mark.slow
def test_idler_train_energy_fractions_whirl_and_xarray(idler, idler_modes):
    md = idler_modes
    np.testing.assert_allclose(md.strain_fraction.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(md.kinetic_fraction.sum(axis=1), 1.0, atol=1e-12)
    names = [b.name for b in idler.bearings]
    assert set(md.parts) == {"shaft:input", "shaft:idler", "shaft:output", "mesh:m1",
                             "mesh:m2", "load_coupling", *(f"bearing:{n}" for n in names)}
    for p in ("mesh:m1", "mesh:m2"):  # each mesh spring is a mode's main strain part somewhere
        assert np.max(md.strain_fraction[:, md.parts.index(p)]) > 0.3, p
    # the label is the whirl of the shaft with the most kinetic energy
    ks = md.kinetic_fraction[:, [md.parts.index(f"shaft:{s}") for s in md.shaft_names]]
    assert md.whirl_shaft == tuple(md.shaft_names[j] for j in np.argmax(ks, axis=1))
    for i, lab in enumerate(md.whirl_label):
        v = md.whirl[i, md.shaft_names.index(md.whirl_shaft[i])]
        assert lab == ("forward" if v > 0.1 else "backward" if v < -0.1 else "-")
    # gyroscopic stiffening of forward, softening of backward whirl, per shaft with its own
    # spin sense (the idler turns about −z): strongly whirling modes localised on one shaft
    fast = jg.modes(idler, 3.0 * float(idler.speed))
    checked = 0
    for i in range(len(md)):
        j = md.shaft_names.index(md.whirl_shaft[i])
        if ks[i, j] < 0.9 or abs(md.whirl[i, j]) < 0.9:
            continue
        k = int(np.argmin(np.abs(fast.frequency - md.frequency[i])))
        d = fast.frequency[k] - md.frequency[i]
        assert d * np.sign(md.whirl[i, j]) >= -1e-6 * md.frequency[i], (i, md.whirl_shaft[i])
        checked += md.whirl_shaft[i] == "idler"
    assert checked >= 2  # the idler's own whirling modes are among them
    ds = md.to_xarray()
    assert list(ds["shaft"].values) == ["input", "idler", "output"]
    assert ds["whirl"].dims == ("mode", "shaft") and ds.sizes["part"] == len(md.parts)
    assert "mesh:m2" in list(ds["part"].values)
    np.testing.assert_allclose(ds["shaft_speed"].values * RPM, md.shaft_speed)
    row = md.table()[0]
    assert {"whirl_input", "whirl_idler", "whirl_output", "whirl_shaft",
            "strain_mesh:m1"} <= set(row)


@pytest.mark.slow
def test_rigid_train_on_a_soft_load_coupling(idler):
    """With the load coupling k_L softened 1e4 times (and the power 100 times, so that the
    static twist stays small) the lowest mode is the whole train turning on it: the shafts
    turn in the speed ratios ρ_s (by hand from the teeth: 1, −z1/z2, z1/z3) and
    ω² ≈ k_L / Σ J_s (ρ_s/ρ_out)², the Rayleigh quotient of that shape (J_s: the shaft's polar
    inertia), an upper bound: the train's own torsional compliance in series lowers it by
    about k_L/(2 k_train) (measured 9e-5 here, 9e-4 at k_L/1e3: linear in k_L)."""
    soft = eqx.tree_at(lambda m: (m.load_stiffness, m.power), idler,
                       (idler.load_stiffness * 1e-4, idler.power * 1e-2))
    md = jg.modes(soft)
    x = md.shapes[:, 0].real
    z1, z2, z3 = TEETH
    rho = np.array([1.0, -z1 / z2, z1 / z3])
    theta, J = [], []
    for i in range(3):
        s, o = soft.substructures[i], soft.offsets[i]
        iz = o + 5 + 6 * np.arange(len(s.node_names))  # every node's θz
        theta.append(x[iz])
        J.append(float(np.sum(np.asarray(s.M)[np.ix_(iz - o, iz - o)])))
    ref = np.mean(theta[2]) / rho[2]
    for i in range(3):
        np.testing.assert_allclose(theta[i], ref * rho[i], rtol=5e-4)
    J_eff = sum(Ji * (r / rho[2]) ** 2 for Ji, r in zip(J, rho))
    f_ref = np.sqrt(float(soft.load_stiffness) / J_eff) / (2 * np.pi)
    assert md.frequency[0] == pytest.approx(f_ref, rel=5e-4)
    assert md.frequency[0] < f_ref  # the Rayleigh quotient bounds it from above
    assert md.strain_fraction[0, md.parts.index("load_coupling")] > 0.999


def _lines_by_hand():
    z1, z2, z3 = TEETH
    # both meshes of the idler have the input mesh frequency: one line for the two
    return {"1x input shaft": 1 / 60, "1x idler shaft": z1 / z2 / 60,
            "1x output shaft": z1 / z3 / 60, "1x mesh m1,m2": z1 / 60,
            "2x mesh m1,m2": 2 * z1 / 60}


def test_train_order_lines_by_hand_fast():
    """From the train's tooth counts (no build); the built model's in the slow test below."""
    top = _train_topology(idler_train(teeth=TEETH, gammas=(0.0, 60.0)))
    o = _train_order_lines(*_orders(top, ("input", "idler", "output")), 2)
    assert o == pytest.approx(_lines_by_hand(), rel=1e-15)
    assert list(o) == list(_lines_by_hand())
    # the two-stage train: two mesh lines, shafts at different speeds
    from _train_fixtures import two_stage_train

    top = _train_topology(two_stage_train(teeth=(20, 40, 25, 50)))
    o = _train_order_lines(*_orders(top, ("input", "counter", "output")), 1)
    assert o == pytest.approx({"1x input shaft": 1 / 60, "1x counter shaft": 0.5 / 60,
                               "1x output shaft": 0.25 / 60, "1x mesh stage1": 20 / 60,
                               "1x mesh stage2": 12.5 / 60}, rel=1e-15)


@pytest.mark.slow
def test_train_order_lines_and_campbell(idler):
    z1, z2, z3 = TEETH
    o = order_lines(idler, mesh_harmonics=2)
    assert o == pytest.approx(_lines_by_hand(), rel=1e-15)
    shafts, meshes = speed_orders(idler)
    assert shafts == {"input": 1, "idler": Fraction(-z1, z2), "output": Fraction(z1, z3)}
    assert meshes == {"m1": z1, "m2": z1}
    cd = jg.campbell_data(idler, [1000.0, 20000.0], max_frequency=2000.0)
    assert set(cd.orders) == set(o)
    ds = cd.to_xarray()
    assert ds["frequency"].dims == ("rpm", "mode")
    assert list(ds["order"].values) == list(o)
    for name, j, r, f in cd.crossings:
        assert f == pytest.approx(cd.orders[name] * r)


@pytest.mark.slow
def test_cli_modes_on_the_builtin_accessory_train(tmp_path):
    import csv

    import xarray as xr

    from jaxgear.cli import main

    out = tmp_path / "m"
    assert main(["modes", "accessory_train", "--max-frequency", "2500", "--campbell",
                 "500:3000:1250", "--out", str(out), "--quiet"]) == 0
    assert {"modes.csv", "modes.nc", "campbell.nc", "campbell.png", "mode_energy.png"} <= {
        p.name for p in out.iterdir()}
    with open(out / "modes.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert {"whirl_shaft", "whirl_input", "whirl_idler", "whirl_pad", "strain_mesh:input_idler",
            "strain_mesh:idler_pad", "strain_bearing:idler_front"} <= set(head)
    strain = [i for i, h in enumerate(head) if h.startswith("strain_") and h != "strain_dominant"]
    for r in rows[2:]:
        assert sum(float(r[i]) for i in strain) == pytest.approx(1.0, abs=1e-9)
    with xr.open_dataset(out / "campbell.nc", engine="h5netcdf") as ds:
        names = list(ds["order"].values)
    # input, idler and pad shaft lines and one line for both meshes (they share the idler)
    assert {"1x input shaft", "1x idler shaft", "1x pad shaft",
            "1x mesh input_idler,idler_pad"} <= set(names)
