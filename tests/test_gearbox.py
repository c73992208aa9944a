"""Assembled gearbox (docs/equations.md): statics by hand, torque path, base loads, gyroscopics."""

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.gearbox import base_loads

G0 = 9.80665
T0 = jnp.asarray(0.0)


def _shaft_mass_props(shaft):
    """Hand mass, centre-of-mass z (body frame) and polar inertia of a shaft from case data."""
    m = mz = ip = 0.0
    z = shaft.z_start
    rho = shaft.material.rho
    for s in shaft.segments:
        ms = rho * math.pi / 4 * (s.d_outer**2 - s.d_inner**2) * s.length
        m, mz, ip = m + ms, mz + ms * (z + s.length / 2), ip + ms * (s.d_outer**2 + s.d_inner**2) / 8
        z += s.length
    for d in shaft.disks:
        m, mz, ip = m + d.mass, mz + d.mass * (shaft.z_start + d.z), ip + d.Ip
    return m, mz / m, ip


@pytest.fixture(scope="module")
def agb(agb_coarse):
    return agb_coarse  # (case, model), 40 mm casing: built once per session (conftest.py)


@pytest.fixture(scope="module")
def stiff(agb):
    """Shafts and casing 1e3 times stiffer, bearing tilt stiffness off: two-bearing statics."""
    case, model = agb
    model = eqx.tree_at(lambda m: [s.K for s in m.substructures], model,
                        [1e3 * s.K for s in model.substructures])
    model = eqx.tree_at(lambda m: [b.k for b in m.bearings], model,
                        [b.k.at[3:5].set(0.0) for b in model.bearings])
    return case, model


def _no_gyro(model):
    """The model with the shafts' gyroscopic matrices zeroed (no spin effects)."""
    return eqx.tree_at(lambda m: [x for s in m.substructures[:2] for x in (s.G_base, s.Gp)], model,
                       [jnp.zeros_like(x) for s in model.substructures[:2] for x in (s.G_base, s.Gp)])


def _bearing_loads(model, q):
    return np.array([np.asarray(b.load(q, jnp.zeros_like(q))) for b in model.bearings])


def _hand_gear_forces(case):
    """F_t, F_r, F_a from ISO 21771 at the reference pitch point (x = 0: a_w = a, α_wt = α_t)."""
    gp = case.gear_pair
    T = case.operating.power / case.operating.speed
    r1 = gp.teeth1 * gp.module_n / math.cos(gp.helix_angle) / 2
    alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
    Ft = T / r1
    return T, r1, Ft, Ft * math.tan(alpha_t), Ft * math.tan(gp.helix_angle)


def _two_bearing_statics(loads, z_a, z_b, x_axis):
    """Bearing loads (shaft on bearing) of a shaft on two radial bearings at z_a, z_b.

    `loads`: list of (force (3,), point (3,)) acting on the shaft. Axial load split equally
    (equal axial stiffness, rigid shaft and casing). Returns (F_a, F_b), each (3,).
    """
    F = sum(f for f, _ in loads)
    A = np.array([x_axis, 0.0, z_a])
    M = sum(np.cross(p - A, f) for f, p in loads)
    L = z_b - z_a
    # moment balance about A of the reactions R = −F_b: ẑL × R_B + M = 0
    Fb = np.array([M[1] / L, -M[0] / L, F[2] / 2])
    Fa = np.array([F[0] - Fb[0], F[1] - Fb[1], F[2] / 2])
    return Fa, Fb


@pytest.mark.parametrize("accel_g", [0.0, 5.0])
def test_static_bearing_reactions_match_hand_statics(stiff, accel_g):
    case, model = stiff
    a_e = accel_g * G0
    q = jg.static_equilibrium(model, jg.LevelFlight(a_e))
    Fb = _bearing_loads(model, q)
    _T, r1, Ft, Fr, Fa = _hand_gear_forces(case)
    z_g = case.driving_shaft.z_start + case.driving_shaft.node("gear_mesh").z
    a = float(model.mesh.mesh.geometry.a_w)
    P = np.array([r1, 0.0, z_g])
    a_eff = np.array([a_e, G0, 0.0])
    # force of the pinion on the wheel at the pitch point: +F_r x̂ (separating), +F_t ŷ
    # (pinion driving counter-clockwise about +z), −F_a ẑ (right-hand pinion, docs/gear-mesh.md#flank-normal-and-projection-vector)
    f_wheel = np.array([Fr, Ft, -Fa])
    for k, (shaft, f_mesh, x_axis, (i, j)) in enumerate(
        ((case.driving_shaft, -f_wheel, 0.0, (0, 1)), (case.driven_shaft, f_wheel, a, (2, 3)))
    ):
        m, z_cm, _ = _shaft_mass_props(shaft)
        nodes = {n.name: shaft.z_start + n.z for n in shaft.nodes}
        z_a, z_b = nodes[case.bearings[i].shaft_node], nodes[case.bearings[j].shaft_node]
        loads = [(f_mesh, P), (-m * a_eff, np.array([x_axis, 0.0, z_cm]))]
        ha, hb = _two_bearing_statics(loads, z_a, z_b, x_axis)
        scale = np.linalg.norm(f_wheel)
        for got, want in ((Fb[i, :3], ha), (Fb[j, :3], hb)):
            assert np.max(np.abs(got - want)) < 0.01 * scale, (k, got, want)
        # force balance of the shaft, per component, to 1 % of the largest component
        tot, want = Fb[i, :3] + Fb[j, :3], f_mesh - m * a_eff
        np.testing.assert_allclose(tot, want, atol=0.01 * np.max(np.abs(want)))


def test_static_torque_path(agb):
    # pinion θz balance: F_n r_b1 cos β_b = T_in; the load coupling carries T_in r_b2 / r_b1
    case, model = agb
    q = jg.static_equilibrium(model, jg.LevelFlight(0.0))
    gp = case.gear_pair
    T = case.operating.power / case.operating.speed
    coupling = -float(model.load_stiffness) * float(q[model.output_dof])  # torque on the shaft
    np.testing.assert_allclose(coupling, T * gp.teeth2 / gp.teeth1, rtol=1e-8)
    md = np.asarray(model.mesh_dofs)
    Q = np.asarray(model.mesh.static_force(q[md]))
    alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
    rb1 = gp.teeth1 * gp.module_n / math.cos(gp.helix_angle) / 2 * math.cos(alpha_t)
    beta_b = math.asin(math.sin(gp.helix_angle) * math.cos(gp.pressure_angle_n))
    np.testing.assert_allclose(np.linalg.norm(Q[0:3]), T / (rb1 * math.cos(beta_b)), rtol=1e-8)


def test_summed_bearing_loads_carry_weight_and_overload(agb):
    # statics of both shafts together: Σ F_b = −(m1 + m2) a_eff (mesh forces are internal)
    case, model = agb
    m_tot = _shaft_mass_props(case.driving_shaft)[0] + _shaft_mass_props(case.driven_shaft)[0]
    for a_e in (0.0, 5 * G0, -5 * G0):
        q = jg.static_equilibrium(model, jg.LevelFlight(a_e))
        S = _bearing_loads(model, q).sum(0)
        np.testing.assert_allclose(S[:3], -m_tot * np.array([a_e, G0, 0.0]), atol=1e-6 * m_tot * G0)


def test_rotating_base_with_zero_speed_is_level_flight_exactly(agb):
    _, model = agb
    rng = np.random.default_rng(1)
    q = jnp.asarray(rng.normal(size=model.n_dof) * 1e-5)
    qd = jnp.asarray(rng.normal(size=model.n_dof) * 1e-2)
    a = base_loads(model, jg.RotatingBase(7.8, speed=0.0), T0, q, qd)
    b = base_loads(model, jg.LevelFlight(0.0), T0, q, qd)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _x_moment(model, k, F):
    """Resultant moment about the body x axis of generalised load F on shaft k."""
    s, o = model.substructures[k], model.offsets[k]
    Fk = np.asarray(F[o : o + s.n_dof])
    pos = np.asarray(s.node_positions)
    Mx = 0.0
    for j in range(len(s.node_names)):
        f, mom = Fk[6 * j : 6 * j + 3], Fk[6 * j + 3 : 6 * j + 6]
        Mx += mom[0] + np.cross(pos[j], f)[0]
    return Mx


def test_gyroscopic_moment_of_spinning_shafts_on_rotating_base(agb):
    # arm about +y at Ω_b, shaft spin ω about +z: dH/dt = Ω_b ŷ × I_p ω ẑ = I_p ω Ω_b x̂ must be
    # supplied by the bearings; the d'Alembert (inertial) load on the shaft is −I_p ω Ω_b x̂.
    case, model = agb
    wb = 5.0
    man = jg.RotatingBase(0.0, speed=wb, gravity=0.0)
    z = jnp.zeros(model.n_dof)
    F_on = base_loads(model, man, T0, z, z)
    F_off = base_loads(_no_gyro(model), man, T0, z, z)
    dF = np.asarray(F_on - F_off)
    for k, shaft in enumerate((case.driving_shaft, case.driven_shaft)):
        ip = _shaft_mass_props(shaft)[2]
        w = float(model.spin[k])
        np.testing.assert_allclose(_x_moment(model, k, dF), -ip * w * wb, rtol=1e-3)


def test_gyroscopic_couple_on_bearings_static(stiff):
    # the same couple as bearing y-loads (two-bearing statics): Σ z_i ΔF_y,i = I_p ω Ω_b
    case, model = stiff
    wb = 5.0
    man = jg.RotatingBase(0.0, speed=wb, gravity=0.0)
    d = _bearing_loads(model, jg.static_equilibrium(model, man)) - _bearing_loads(
        _no_gyro(model), jg.static_equilibrium(_no_gyro(model), man))
    for k, (shaft, (i, j)) in enumerate(((case.driving_shaft, (0, 1)), (case.driven_shaft, (2, 3)))):
        ip = _shaft_mass_props(shaft)[2]
        w = float(model.spin[k])
        nodes = {n.name: shaft.z_start + n.z for n in shaft.nodes}
        z_i, z_j = nodes[case.bearings[i].shaft_node], nodes[case.bearings[j].shaft_node]
        couple = z_i * d[i, 1] + z_j * d[j, 1]
        np.testing.assert_allclose(couple, ip * w * wb, rtol=1e-2)
        # a pure couple: the y-loads are equal and opposite
        assert abs(d[i, 1] + d[j, 1]) < 1e-2 * abs(d[i, 1])


@pytest.mark.slow  # two rotating-base compiles (~27 s)
def test_steady_rotation_folded_into_linear_operators(agb):
    """RotatingBase (constant Ω): the folded operators give the same η̈ as forming the
    rotating-frame terms at every evaluation (centripetal, Euler, Coriolis, gyroscopic)."""
    from jaxgear import solve

    _, model = agb
    man = jg.RotatingBase(7.8, 58.6)
    red = solve.reduce_system(model, man, 0.01)
    assert red.base_folded
    # the same motion as a GeneralManeuver (not marked steady: terms formed per evaluation)
    gen = jg.GeneralManeuver(acceleration=lambda t: man.a_eff(t) - jnp.array([0.0, jg.G0, 0.0]),
                             omega_fn=man.omega)
    np.testing.assert_allclose(np.asarray(gen.a_eff(0.3)), np.asarray(man.a_eff(0.3)), rtol=1e-14)
    unf = solve.reduce_system(model, gen, 0.01)
    assert not unf.base_folded
    rng = np.random.default_rng(3)
    for _ in range(3):
        eta = jnp.asarray(1e-6 * rng.standard_normal(model.n_modes))
        etad = jnp.asarray(1e-3 * rng.standard_normal(model.n_modes))
        a = solve.reduced_accel(man, red, 0.013, eta, etad)
        b = solve.reduced_accel(gen, unf, 0.013, eta, etad)
        assert float(jnp.max(jnp.abs(a - b))) < 1e-10 * float(jnp.max(jnp.abs(b)))


def test_runtime_mesh_with_tabulated_stiffness(agb):
    """The built model's run-time mesh force (FourierMeshStiffness tabulated in phase, cubic
    Hermite) equals GearMesh.force with the series itself: values and Jacobians to 1e-9."""
    import jax

    _, model = agb
    rt = model.mesh.runtime()
    assert rt.k_table is not None
    gm = model.mesh.mesh
    q_s = jg.static_equilibrium(model, jg.LevelFlight(10 * jg.G0))
    q0 = np.asarray(q_s[np.asarray(model.mesh_dofs)])
    rng = np.random.default_rng(5)
    for i in range(6):
        q = jnp.asarray(q0 * (1.0 + 0.05 * rng.standard_normal(12)))
        qd = jnp.asarray(1e-3 * rng.standard_normal(12))
        t = float(rng.uniform(0.0, 0.02))
        ramp = 1.0 if i % 2 == 0 else 0.6

        def ref(a, b, t=t, ramp=ramp):
            return gm.force(t, a, b, ramp).generalized_force

        def new(a, b, t=t, ramp=ramp):
            return rt.generalized_force(t, a, b, ramp)

        g0 = ref(q, qd)
        assert float(jnp.max(jnp.abs(new(q, qd) - g0))) < 1e-9 * float(jnp.max(jnp.abs(g0)))
        for J0, J1 in zip(jax.jacrev(ref, argnums=(0, 1))(q, qd),
                          jax.jacrev(new, argnums=(0, 1))(q, qd)):
            assert float(jnp.max(jnp.abs(J1 - J0))) < 1e-9 * float(jnp.max(jnp.abs(J0)))
