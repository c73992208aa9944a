"""Element contracts (docs/bearings.md): a bearing type defined in this file only, selected
from a case file by `type = "..."`, runs through build, the static equilibrium, simulate,
sweep and `jax.grad`; floating bearings and bearings to rigid ground pass hand statics; a
`tree_at` on the speed changes the whole model; a maneuver profile parameter has a gradient.
"""

import dataclasses
import pathlib
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

import jaxgear as jg

DATA = pathlib.Path(__file__).parent / "data"


# ------------------------------------------- a new bearing type, nothing in the package edited
class CubicBearing(jg.AbstractBearing):
    """Diagonal linear bearing plus a cubic radial hardening k3 |x_r|² x_r (x and y)."""

    name: str = eqx.field(static=True)
    shaft_dofs: tuple[int, ...] = eqx.field(static=True)
    casing_dofs: tuple[int, ...] | None = eqx.field(static=True)
    k: jax.Array
    c: jax.Array
    k3: jax.Array

    def force(self, q, qdot, t):
        hard = self.k3 * (q[0] ** 2 + q[1] ** 2) * jnp.zeros(6).at[0:2].set(q[0:2])
        return self.k * q + self.c * qdot + hard

    def linearise(self, q0):
        K = jax.jacfwd(lambda x: self.force(x, jnp.zeros(6), 0.0))(q0)
        return K, jnp.diag(self.c)


@dataclasses.dataclass(frozen=True)
class CubicBearingSpec(jg.BearingSpec):
    type_name = "cubic_test"
    k_radial: float = dataclasses.field(default=5e8, metadata={"unit": "N_per_m"})
    k_axial: float = dataclasses.field(default=2e8, metadata={"unit": "N_per_m"})
    k_tilt: float = dataclasses.field(default=5e4, metadata={"unit": "Nm_per_rad"})
    c_radial: float = dataclasses.field(default=2e3, metadata={"unit": "Ns_per_m"})
    k3: float = dataclasses.field(default=0.0, metadata={"doc": "cubic hardening, N/m^3"})

    def element(self, *, shaft_dofs, casing_dofs):
        kr, ka, kt = self.k_radial, self.k_axial, self.k_tilt
        return CubicBearing(name=self.name, shaft_dofs=shaft_dofs, casing_dofs=casing_dofs,
                            k=jnp.array([kr, kr, ka, kt, kt, 0.0]),
                            c=jnp.array([self.c_radial, self.c_radial, 0, 0, 0, 0.0]),
                            k3=jnp.asarray(self.k3))


# ---------------------------------------------------------------------------------- helpers
K3 = 2e19  # N/m^3: at the AGB's ~40 µm bearing deflections, +60 % radial stiffness


@pytest.fixture(scope="module")
def coarse_case():
    return jg.load_case(DATA / "agb_coarse_reference_case.toml")


@pytest.fixture(scope="module")
def coarse_model(coarse_case):
    """The built coarse case (linear bearings), built once for this file."""
    return jg.build(coarse_case)


def _cubic_case(case, k3):
    bs = tuple(CubicBearingSpec(name=b.name, shaft=b.shaft, shaft_node=b.shaft_node,
                                casing_node=b.casing_node, k_radial=b.k_radial,
                                k_axial=b.k_axial, k_tilt=b.k_tilt, c_radial=b.c_radial, k3=k3)
               for b in case.bearings)
    return dataclasses.replace(case, bearings=bs)


def _loads(model, q):
    return jnp.stack([b.load(q, jnp.zeros_like(q)) for b in model.bearings])


def _shaft_mass(model, k):
    s = model.substructures[k]
    return float((s.R.T @ s.M @ s.R)[0, 0])


@pytest.fixture(scope="module")
def cubic(coarse_case, tmp_path_factory):
    path = tmp_path_factory.mktemp("cubic") / "case.toml"
    jg.save_case(_cubic_case(coarse_case, K3), path)
    return path, jg.build(jg.load_case(path))


# ------------------------------------------------------------------------------------ tests
def test_new_bearing_type_from_a_case_file(cubic, coarse_model):
    path, model = cubic
    assert path.read_text().count('type = "cubic_test"') == 4
    assert all(isinstance(b, CubicBearing) for b in model.bearings)
    # with k3 = 0 it is the linear bearing: the same static equilibrium as the built-in case
    lin = coarse_model
    zero = eqx.tree_at(lambda m: [b.k3 for b in m.bearings], model,
                       [jnp.zeros(()) for _ in model.bearings])
    man = jg.LevelFlight(30 * jg.G0)
    q_lin, q_zero = jg.static_equilibrium(lin, man), jg.static_equilibrium(zero, man)
    np.testing.assert_allclose(np.asarray(q_zero), np.asarray(q_lin), rtol=0,
                               atol=1e-12 * float(jnp.max(jnp.abs(q_lin))))
    # with k3 > 0: the shafts' d'Alembert load is still carried by the bearings exactly, the
    # bearings are stiffer (smaller journal deflection), and the nonlinear residual is zero
    q = jg.static_equilibrium(model, man)
    S = np.asarray(_loads(model, q).sum(0))
    m_tot = _shaft_mass(model, 0) + _shaft_mass(model, 1)
    np.testing.assert_allclose(S[:3], -m_tot * np.array([30 * jg.G0, jg.G0, 0.0]),
                               atol=1e-6 * m_tot * jg.G0)
    x_lin = np.asarray(lin.bearings[2].relative(q_lin, q_lin)[0][:2])
    x_nl = np.asarray(model.bearings[2].relative(q, q)[0][:2])
    assert np.linalg.norm(x_nl) < 0.9 * np.linalg.norm(x_lin)


def test_gradient_through_the_new_bearing(cubic):
    _, model = cubic
    man = jg.LevelFlight(30 * jg.G0)

    def radial3(k3):
        m = eqx.tree_at(lambda m: [b.k3 for b in m.bearings], model, [k3] * 4)
        F = m.bearings[2].load(q := jg.static_equilibrium(m, man), jnp.zeros_like(q))
        return jnp.sqrt(F[0] ** 2 + F[1] ** 2)

    g = jax.grad(radial3)(jnp.asarray(K3))
    fd = central_difference(lambda k: float(radial3(jnp.asarray(k))), K3, 1e-3 * K3)
    assert abs(float(g)) > 0.0
    np.testing.assert_allclose(float(g), fd, rtol=1e-5)


@pytest.mark.slow
def test_new_bearing_through_simulate_sweep_and_grad(cubic):
    _, model = cubic
    kw = {"duration": 0.004, "transient": 0.002}
    res = jg.simulate(model, jg.LevelFlight(20 * jg.G0), **kw)
    assert res.result == jg.RESULTS.successful
    sw = jg.sweep(model, accel_g=jnp.array([0.0, 20.0]), **kw)
    np.testing.assert_allclose(np.asarray(sw.summary["bearing3_radial_mean"])[1],
                               float(jg.summarize(res)["bearing3_radial_mean"]), rtol=1e-4)

    def f(k3):
        m = eqx.tree_at(lambda m: [b.k3 for b in m.bearings], model, [k3] * 4)
        return jg.summarize(jg.simulate(m, jg.LevelFlight(20 * jg.G0), **kw))["bearing3_radial_mean"]

    # reverse mode through the solve runs (the value is checked against a central
    # difference through the static equilibrium in test_gradient_through_the_new_bearing;
    # a central difference of this 4 ms adaptive solve is too noisy to compare at 1e-3)
    g = jax.grad(f)(jnp.asarray(K3))
    assert np.isfinite(float(g)) and float(g) > 0.0  # the sign of the central difference (7e-20)


def _floating_rigid_case(case):
    """Rigid ground; bearing 1 and 4 locate their shafts axially, 2 and 3 float."""
    bs = list(case.bearings)
    for i in (1, 2):
        bs[i] = dataclasses.replace(bs[i], k_axial=0.0, c_axial=0.0)
    return dataclasses.replace(case, bearings=tuple(bs), casing=jg.RigidCasing())


@pytest.fixture(scope="module")
def rigid(coarse_case):
    case = _floating_rigid_case(coarse_case)
    return case, jg.build(case)


def test_floating_bearings_on_rigid_ground_hand_statics(rigid):
    _case, model = rigid
    assert len(model.substructures) == 2 and model.measurement_dofs is None
    assert all(b.casing_dofs is None for b in model.bearings)
    a = jnp.array([10 * jg.G0, 0.0, 25 * jg.G0])  # load-factor vector, body frame
    man = jg.LevelFlight(a)
    a_eff = np.asarray(man.a_eff(0.0))
    np.testing.assert_allclose(a_eff, [10 * jg.G0, jg.G0, 25 * jg.G0], rtol=1e-15)
    q = jg.static_equilibrium(model, man)
    F = np.asarray(_loads(model, q))
    Q = np.asarray(model.mesh.static_force(q[np.asarray(model.mesh_dofs)]))
    m1, m2 = _shaft_mass(model, 0), _shaft_mass(model, 1)
    # the axial load (helical mesh force + overload along z) goes to the locating bearing only
    assert F[1, 2] == 0.0 and F[2, 2] == 0.0
    assert abs(Q[2]) > 1e3  # the helix puts ~10 kN axially on each shaft
    np.testing.assert_allclose(F[0, 2], Q[2] - m1 * a_eff[2], rtol=1e-8)
    np.testing.assert_allclose(F[3, 2], Q[8] - m2 * a_eff[2], rtol=1e-8)
    # to rigid ground the bearings carry the shafts' d'Alembert load, all three components
    np.testing.assert_allclose(F[:, :3].sum(0), -(m1 + m2) * a_eff, rtol=0,
                               atol=1e-6 * (m1 + m2) * jg.G0)


@pytest.mark.slow
def test_rigid_ground_case_runs(rigid):
    _, model = rigid
    res = jg.simulate(model, jg.LevelFlight(20 * jg.G0), duration=0.004, transient=0.002)
    assert res.result == jg.RESULTS.successful
    assert float(jnp.max(jnp.abs(res.accel_measurement))) == 0.0
    Fn = float(jnp.mean(res.mesh["force_normal"]))
    assert abs(Fn / 43116.0 - 1.0) < 0.01  # the transmitted torque (experiments/README.md)


def test_tree_at_on_speed_changes_the_whole_model(coarse_model):
    model = coarse_model
    w0 = float(model.speed)
    m2 = eqx.tree_at(lambda m: m.speed, model, jnp.asarray(1.1 * w0))
    np.testing.assert_allclose(float(m2.mesh.mesh.omega1), 1.1 * w0, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(m2.spin), 1.1 * np.asarray(model.spin), rtol=1e-15)
    np.testing.assert_allclose(float(m2.input_torque), float(model.input_torque) / 1.1, rtol=1e-14)
    np.testing.assert_allclose(float(m2.mesh.mesh.f_m), 1.1 * float(model.mesh.mesh.f_m),
                               rtol=1e-14)
    man = jg.RotatingBase(7.8, speed_rpm=47.9)  # gyroscopic loads depend on the spin too

    def radial1(w):
        m = eqx.tree_at(lambda m: m.speed, model, w)
        q = jg.static_equilibrium(m, man)
        F = m.bearings[0].load(q, jnp.zeros_like(q))
        return jnp.sqrt(F[0] ** 2 + F[1] ** 2)

    g = jax.grad(radial1)(jnp.asarray(w0))
    fd = central_difference(lambda w: float(radial1(jnp.asarray(w))), w0, 1e-4 * w0)
    assert abs(g) > 0
    np.testing.assert_allclose(float(g), fd, rtol=1e-5)


class _Scale(eqx.Module):
    """A time profile with a parameter: s(t) = s0 (1 + 0.5 sin(2π t / 0.1))."""

    s0: jax.Array

    def __call__(self, t):
        return self.s0 * (1.0 + 0.5 * jnp.sin(2 * jnp.pi * t / 0.1))


@pytest.mark.slow  # gradients of the statics at two times plus FD (~28 s)
def test_profile_parameter_has_a_gradient(coarse_model):
    model = coarse_model

    def bx(s0, t):
        man = jg.LevelFlight(20 * jg.G0, profile=_Scale(s0))
        q = jg.static_equilibrium(model, man, t=t)
        return model.bearings[3].load(q, jnp.zeros_like(q))[0]

    for t in (0.0, 0.02):
        g = jax.grad(bx)(jnp.asarray(0.8), t)
        fd = central_difference(lambda s, t=t: float(bx(jnp.asarray(s), t)), 0.8, 1e-3)
        assert abs(float(g)) > 1e3
        np.testing.assert_allclose(float(g), fd, rtol=1e-6)
    # the profile's parameter is a leaf of the maneuver: filter_grad sees it
    man = jg.LevelFlight(20 * jg.G0, profile=_Scale(jnp.asarray(0.8)))
    gm = eqx.filter_grad(lambda mm: mm.a_eff(0.02)[0])(man)
    np.testing.assert_allclose(float(gm.profile.s0), 20 * jg.G0 * (1 + 0.5 * np.sin(0.4 * np.pi)),
                               rtol=1e-14)


def test_level_flight_shape_checked_under_tracing():
    with pytest.raises(ValueError, match=r"LevelFlight: accel has shape \(2,\)"):
        jg.LevelFlight(jnp.ones(2))
    with pytest.raises(ValueError, match=r"LevelFlight: accel has shape \(2,\)"):
        jax.jit(lambda a: jg.LevelFlight(a).accel)(jnp.ones(2))


def test_build_in_float32_stops_with_one_line():
    code = "import jaxgear as jg; jg.build(jg.cases.centrifuge_rig_linear())"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                       env={"JAX_ENABLE_X64": "0", "PATH": "", "PYTHONPATH": ":".join(sys.path)})
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert "jaxgear needs float64" in last and "jax_enable_x64" in last, last


def test_result_message():
    assert jg.result_message(jg.RESULTS.successful) is None
    msg = jg.result_message(jg.RESULTS.center_distance_out_of_range)
    assert "centre-distance offset" in msg and "\n" not in msg
    batch = jax.vmap(lambda x: jg.RESULTS.where(x > 0, jg.RESULTS.negative_backlash,
                                                jg.RESULTS.successful))(jnp.array([-1.0, 1.0]))
    assert jg.result_message(batch).startswith("case 1: backlash half gap b < 0")


@pytest.mark.slow  # a rebuild and an FD gradient (~22 s)
def test_tree_at_on_E_equals_a_rebuild_and_has_a_gradient(coarse_case, coarse_model):
    """Young's modulus is stored once per material: a tree_at on the shafts' and the gear
    pair's E gives the model built from the case with those moduli (stiffness matrix, mesh
    stiffness and damping, static equilibrium), and its gradient matches a central
    difference."""
    model = coarse_model
    f = 1.15
    c = coarse_case

    def scaled(mat):
        return dataclasses.replace(mat, E=f * mat.E)

    case2 = dataclasses.replace(
        c, driving_shaft=dataclasses.replace(c.driving_shaft, material=scaled(c.driving_shaft.material)),
        driven_shaft=dataclasses.replace(c.driven_shaft, material=scaled(c.driven_shaft.material)),
        gear_pair=dataclasses.replace(c.gear_pair, material=scaled(c.gear_pair.material)))
    rebuilt = jg.build(case2)

    def with_E(m, s):
        return eqx.tree_at(lambda m: (m.substructures[0].E, m.substructures[1].E, m.mesh.mesh.E),
                           m, (s * m.substructures[0].E, s * m.substructures[1].E,
                               s * m.mesh.mesh.E))

    m2 = with_E(model, f)
    K2, Kr = np.asarray(m2.stiffness_matrix()), np.asarray(rebuilt.stiffness_matrix())
    np.testing.assert_allclose(K2, Kr, rtol=0, atol=1e-10 * np.max(np.abs(Kr)))
    for a, b in ((m2.mesh.mesh.mean_stiffness(0.0), rebuilt.mesh.mesh.mean_stiffness(0.0)),
                 (m2.mesh.mesh.mesh_stiffness(0.3, 1e-5), rebuilt.mesh.mesh.mesh_stiffness(0.3, 1e-5)),
                 (m2.mesh.mesh.damping, rebuilt.mesh.mesh.damping)):
        np.testing.assert_allclose(float(a), float(b), rtol=1e-10)
    man = jg.LevelFlight(20 * jg.G0)
    q2, qr = jg.static_equilibrium(m2, man), jg.static_equilibrium(rebuilt, man)
    np.testing.assert_allclose(np.asarray(q2), np.asarray(qr), rtol=0,
                               atol=1e-9 * float(jnp.max(jnp.abs(qr))))

    def dte(s):  # static mesh deflection along the flank normal: set by every E
        q = jg.static_equilibrium(with_E(model, s), man)
        return model.mesh.mesh.deflection(q[np.asarray(model.mesh_dofs)], 0.0)

    g = jax.grad(dte)(jnp.asarray(1.0))
    fd = central_difference(lambda s: float(dte(jnp.asarray(s))), 1.0, 1e-4)
    assert float(g) < 0  # stiffer: less deflection
    np.testing.assert_allclose(float(g), fd, rtol=1e-6)
