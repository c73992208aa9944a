"""Parts of a gear train beyond linear bearings on rigid ground: rolling-element bearings (the
static equilibrium with every mesh and the nonlinear bearings, the element loads, the lives by
bearing name), a flexible casing with one bore per bearing (the bore loads, the limit of a
very stiff casing, the casing acceleration), and `jg.study` of a train (per-mesh and by-name
per-bearing metrics per case).

Small trains from tests/_train_fixtures.py (ISO 6336 constant mesh stiffness, spur, no
gravity where hand statics are compared). The fast tests build one small linear train and use
no solve; the others are in the slow tier. Each one's measured time is in its docstring,
measured on 2 cores shared with other jobs (load 10-19): several times less on an idle
machine, but over the slow tier's 90 s there (the rolling bearings' compiles dominate).
"""

import dataclasses
import itertools
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from _train_fixtures import idler_box_casing, idler_train, rolling_idler_train

import jaxgear as jg
from jaxgear import build_train
from jaxgear.gearbox import model_bearings
from jaxgear.metrics import BEARING_METRIC_NAMES, model_summary_names
from jaxgear.rolling import RollingBearing

ALPHA = math.radians(25.0)  # the AGB's normal pressure angle; spur, no profile shift
M_N = 4.25e-3
TEETH, GAMMAS = (23, 41, 57), (0.0, 60.0)  # idler_train's defaults
LIFE = ("L10h", "L10r", "contact_stress_max")
NO_GRAVITY = jg.LevelFlight(accel=0.0, gravity=0.0)  # the hand statics
LEVEL = jg.LevelFlight(accel=0.0)  # level flight at 1 g, as a study's overload 0 g


def _rb(z):
    return 0.5 * M_N * z * math.cos(ALPHA)


def _with_te(train):
    """`train` with the AGB's transmission error on every mesh (an excitation; the statics,
    taken without TE, do not change)."""
    gp = jg.cases.agb_linear().gear_pair
    te = {"te_amplitudes": gp.te_amplitudes, "te_phases": gp.te_phases}
    return dataclasses.replace(train, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(m.pair, **te)) for m in train.meshes))


@pytest.fixture(scope="module")
def rolling_model():
    return build_train(_with_te(rolling_idler_train()))


# ------------------------------------------------------------------------------ fast tests


def test_accessory_train_rolling_bearings_sized_to_the_journals():
    from jaxgear._build import _shaft_diameter_at_gear
    from jaxgear.bearing_catalogue import lookup

    t, lin = jg.cases.TRAINS["accessory_train_rolling"](), jg.cases.TRAINS["accessory_train"]()
    assert tuple(b.designation for b in t.bearings) == ("6208", "NU208", "NU210", "6310",
                                                         "NU210", "6210")
    assert all(isinstance(b, jg.BallBearing if b.designation[0] == "6" else jg.RollerBearing)
               for b in t.bearings)
    assert all(b.clearance > 0 for b in t.bearings)  # operating clearance, no preload
    for b in t.bearings:  # the catalogue bore is the shaft's diameter at the bearing node
        s = next(x for x in t.shafts if x.name == b.shaft)
        z = next(n.z for n in s.nodes if n.name == b.shaft_node)
        assert _shaft_diameter_at_gear(s, z) == pytest.approx(lookup(b.designation)["d"],
                                                              rel=1e-12), b.name
    # the same train otherwise; the linear one keeps the AGB's springs (its recorded results)
    assert dataclasses.replace(t, name=lin.name, description=lin.description,
                               bearings=lin.bearings) == lin
    assert all(type(b) is jg.Bearing and b.k_radial == 5e8 for b in lin.bearings)
    assert "Rolling bearings" in t.description


# slow tier: it builds a train (6 s warm, 23 s as a worker's first train)
@pytest.mark.slow
def test_study_metrics_of_a_train(tmp_path):
    """A study of a train keeps by default every summary name of the model, the per-mesh and
    by-name per-bearing ones included (no life metrics on linear bearings), and refuses an
    unknown bearing name before writing. Measured 4.9 s after another train's build in the
    process (23 s cold), at load 10 on the 2 shared cores."""
    from jaxgear.study import model_metrics, study

    model = build_train(idler_train())
    default, life = model_metrics(model)
    assert default == model_summary_names(model) and life == ()
    assert {"mesh_m2_dte_rms", "mesh_m1_force_normal_mean", "bearing_i_bearing3_radial_mean",
            "bearing_o_bearing4_angle_deg", "bearing6_radial_p2p"} <= set(default)
    for bad in ("bearing_nope_radial_mean", "bearing1_L10h"):
        with pytest.raises(ValueError, match=rf"study: metrics \['{bad}'\] unknown"):
            study(model, {"mesh_m2.damping_ratio": jg.sampling.Uniform(0.04, 0.06)}, n=1,
                  store=tmp_path / "s.nc", metrics=["bearing_i_bearing3_radial_mean", bad])
    assert not (tmp_path / "s.nc").exists()


# ------------------------------------------------------------------------------ slow tests


@pytest.mark.slow
def test_rolling_train_lives_by_bearing_name(rolling_model, tmp_path):
    """A response with every journal pushed 30 µm off centre and given bearing loads: the
    life metrics come numbered and by bearing name, one value under two names; the ISO 281
    life of a roller bearing by hand; the bearings' speeds are their shafts'. Measured 52 s
    (+ 41 s the build: a compile per bearing size) at load 10."""
    import _synthetic as syn

    from jaxgear.study import model_metrics, study

    model = rolling_model
    bs = model_bearings(model)
    names = [b.name for b in bs]
    spin = np.asarray(model.spin)
    shaft_of = {"in": 0, "i": 1, "o": 2}
    for b in bs:
        assert isinstance(b, RollingBearing)
        assert float(b.shaft_speed) == pytest.approx(spin[shaft_of[b.name.split("_")[0]]],
                                                     rel=1e-14)
    n = model.mass_matrix().shape[0]
    q0 = np.zeros(n)
    for i, b in enumerate(bs):
        th = 0.7 * i  # a different direction per bearing
        q0[np.asarray(b.shaft_dofs[:2])] = 30e-6 * np.array([math.cos(th), math.sin(th)])
    base = syn.response()
    ts = np.asarray(base.ts)
    T = ts.shape[0]
    # radial loads of 10-30 kN with a 10 % ripple at the mesh frequency (the ISO 281 life
    # takes the loads; the element-load life and the contact stress the journal state)
    loads = np.zeros((T, 6, 6))
    ripple = 1.0 + 0.1 * np.sin(2 * np.pi * syn.F_MESH * ts)
    for i in range(6):
        loads[:, i, 0] = (10e3 + 4e3 * i) * math.cos(0.7 * i) * ripple
        loads[:, i, 1] = (10e3 + 4e3 * i) * math.sin(0.7 * i) * ripple
    res = dataclasses.replace(base, q=jnp.tile(q0, (T, 1)), qdot=jnp.zeros((T, n)),
                              q_static=jnp.asarray(q0), bearing_loads=jnp.asarray(loads),
                              extra_meshes=(base.mesh,), mesh_names=("m1", "m2"),
                              mesh_frequencies=(syn.F_MESH, syn.F_MESH))
    out = jg.summarize(res, model)
    numbered = [f"bearing{i}_{k}" for i in range(1, 7) for k in LIFE]
    by_name = [f"bearing_{nm}_{k}" for nm in names for k in LIFE]
    assert tuple(out) == model_summary_names(model) + tuple(numbered) + tuple(by_name)
    assert model_metrics(model) == (model_summary_names(model), tuple(numbered + by_name))
    for i, nm in enumerate(names, start=1):
        for k in (*LIFE, *BEARING_METRIC_NAMES):
            assert out[f"bearing_{nm}_{k}"] == out[f"bearing{i}_{k}"], (nm, k)
    # the idler's NU210 (bearing 3): P = F_r, L10h = 1e6 (C/P_m)^(10/3) / (60 n) with
    # P_m = (mean F_r^(10/3))^(3/10), n its shaft's speed in r/min
    p = 10.0 / 3.0
    Fr = np.hypot(loads[:, 2, 0], loads[:, 2, 1])
    Pm = np.mean(Fr**p) ** (1.0 / p)
    rpm = abs(spin[1]) * 60.0 / (2.0 * math.pi)
    assert names[2] == "i_bearing3"
    assert float(out["bearing_i_bearing3_L10h"]) == pytest.approx(
        1e6 * (73.5e3 / Pm) ** p / (60.0 * rpm), rel=1e-9)
    # a study accepts the by-name life metrics and refuses an unknown bearing before writing
    with pytest.raises(ValueError, match=r"study: metrics \['bearing_nope_L10h'\] unknown"):
        study(model, {"mesh_m2.damping_ratio": jg.sampling.Uniform(0.04, 0.06)}, n=1,
              store=tmp_path / "s.nc", metrics=["bearing_i_bearing3_L10h", "bearing_nope_L10h"])
    assert not (tmp_path / "s.nc").exists()


def _bearing_force(b, q):
    x = jnp.asarray(q[np.asarray(b.shaft_dofs)])
    if b.casing_dofs is not None:
        x = x - jnp.asarray(q[np.asarray(b.casing_dofs)])
    return np.asarray(b.force(x, jnp.zeros(6), 0.0)), x


def _mesh_out(model, q, k, name):
    """Mesh output `name` of mesh k at the state q, without the TE (the static equilibrium's
    mean mesh: its force is the mean mesh force)."""
    el, dofs = model.meshes[k], np.asarray(model.meshes_dofs[k])
    el = eqx.tree_at(lambda e: e.mesh.error.amplitudes, el,
                     jnp.zeros_like(el.mesh.error.amplitudes))
    return float(el.outputs(0.0, q[dofs], np.zeros(12))[name])


def _idler_hand_statics(model, q, force):
    """The hand statics of idler_train (as tests/test_train_statics.py): the mesh forces, the
    torque ratio, and the vector sum of the bearing loads of each shaft (`force(b, q)`, the
    load of bearing b on its seat); returns the largest relative misfit."""
    (z1, zi, z3), (g1, g2) = TEETH, GAMMAS
    T_in = float(model.input_torque)
    F = T_in / _rb(z1)
    errs = [abs(float(model.load_stiffness) * q[model.output_dof] / (T_in * z3 / z1) - 1.0),
            abs(_mesh_out(model, q, 0, "force_normal") / F - 1.0),
            abs(_mesh_out(model, q, 1, "force_normal") / F - 1.0)]

    def normal(k, gamma_deg, flank, za, zb):
        a = 0.5 * M_N * (za + zb)
        alpha = math.acos(a * math.cos(ALPHA) / (a + _mesh_out(model, q, k,
                                                               "center_distance_offset")))
        g = math.radians(gamma_deg)
        ec, et = np.array([math.cos(g), math.sin(g)]), np.array([-math.sin(g), math.cos(g)])
        return math.sin(alpha) * ec + flank * math.cos(alpha) * et

    n1, n2 = normal(0, g1, +1, z1, zi), normal(1, g2, -1, zi, z3)
    for prefix, expected in (("in_", -F * n1), ("i_", F * n1 - F * n2), ("o_", F * n2)):
        total = sum(force(b, q)[:2] for b in model.bearings if b.name.startswith(prefix))
        errs.append(float(np.max(np.abs(total - expected))) / F)
    return max(errs)


@pytest.fixture(scope="module")
def rolling_static(rolling_model):
    return np.asarray(jg.static_equilibrium(rolling_model, NO_GRAVITY))


@pytest.mark.slow
def test_rolling_idler_statics_against_hand_statics(rolling_model, rolling_static):
    """The static equilibrium of every mesh with the nonlinear rolling bearings: the element
    loads of each bearing add up to its load, and the bearing loads of each shaft to its mesh
    forces (the idler's: the vector sum of two). Measured 81 s (+ 59 s the statics compile)
    at load 11."""
    model, q = rolling_model, rolling_static
    assert _idler_hand_statics(model, q, lambda b, q: _bearing_force(b, q)[0]) < 1e-9
    for b in model_bearings(model):
        F, x = _bearing_force(b, q)
        Q = np.asarray(b.element_loads(x, 0.0))  # (Z,), N
        psi = np.asarray(b.angles(0.0))
        if b.kind == "ball":  # along each contact's normal (its loaded contact angle)
            _, G, _ = b.contacts(x, 0.0)
            G = np.asarray(G)[:, :2]
        else:  # rollers: radial, each the sum over its slices
            G = np.stack([np.cos(psi), np.sin(psi)], axis=1)
        res_part = np.asarray(b.K_res)[:2] * np.asarray(x)[:2]  # the residual stiffness
        assert Q @ G + res_part == pytest.approx(F[:2], rel=1e-9, abs=1e-9 * np.hypot(*F[:2]))
        assert np.max(Q) > 0.1 * np.hypot(*F[:2]) and np.min(Q) >= 0.0  # a load zone
        assert np.sum(Q > 1.0) < b.n_elements  # with clearance, not every element is loaded
    # ISO 281 at the static state by hand for the rollers (P = F_r): L10h = 1e6 (C/F_r)^(10/3)
    # / (60 n), n in r/min; static_life names them by number
    life = jg.static_life(model, NO_GRAVITY)
    for i, b in enumerate(model_bearings(model), start=1):
        if b.kind != "roller":
            continue
        Fr = float(np.hypot(*_bearing_force(b, q)[0][:2]))
        rpm = abs(float(b.shaft_speed)) * 60 / (2 * math.pi)
        assert float(life[f"bearing{i}_L10h"]) == pytest.approx(
            1e6 * (float(b.C) / Fr) ** (10 / 3) / (60 * rpm), rel=1e-6)


SIM = {"duration": 0.012, "transient": 0.004}


@pytest.fixture(scope="module")
def rolling_response(rolling_model):
    return jg.simulate(rolling_model, LEVEL, **SIM)


@pytest.mark.slow
def test_rolling_idler_simulates_and_summarises_by_name(rolling_model, rolling_response):
    """The dynamic response of the rolling-bearing train: per-mesh and by-name per-bearing
    summaries, lives by name equal to the numbered ones, and the window's lives close to the
    static ones (the mean equivalent load is the static load plus small vibration: 2 %).
    Measured 119 s (+ 148 s the build and the simulation) at load 11."""
    model, res = rolling_model, rolling_response
    out = jg.summarize(res, model)
    names = [b.name for b in model.bearings]
    assert set(model_summary_names(model)) <= set(out)
    for i, nm in enumerate(names, start=1):
        for k in (*LIFE, *BEARING_METRIC_NAMES):
            assert out[f"bearing_{nm}_{k}"] == out[f"bearing{i}_{k}"]
    static = jg.static_life(model, LEVEL)
    for i in range(1, 7):
        assert float(out[f"bearing{i}_L10h"]) == pytest.approx(float(static[f"bearing{i}_L10h"]),
                                                               rel=0.02)
    # the idler passes the input mesh's normal force on (T_in / r_b1 in both meshes)
    F = float(model.input_torque) / _rb(TEETH[0])
    assert float(out["mesh_m1_force_normal_mean"]) == pytest.approx(F, rel=2e-3)
    assert float(out["mesh_m2_force_normal_mean"]) == pytest.approx(F, rel=2e-3)
    assert all(np.isfinite(float(v)) for v in out.values())


@pytest.mark.slow
def test_study_of_a_rolling_train_keeps_per_mesh_and_by_name_metrics(
        rolling_model, rolling_response, tmp_path):
    """`jg.study` of the train: each case's summary carries the per-mesh and by-name
    per-bearing metrics (and the lives by name, asked for); with the one parameter held at its
    model value (a 1e-9 wide range) every stored metric equals the direct simulation's
    summary. Measured 251 s (two cases, one batched compile) at load 13."""
    from jaxgear.study import model_metrics, study

    model = rolling_model
    default, life = model_metrics(model)
    assert "mesh_m2_force_normal_mean" in default and "bearing_i_bearing3_radial_mean" in default
    z = float(jg.sensitivity.get_parameters(model, LEVEL, ["mesh_m2.damping_ratio"])[
        "mesh_m2.damping_ratio"])
    metrics = (*default, *life)
    r = study(model, {"mesh_m2.damping_ratio": jg.sampling.Uniform(z * (1 - 1e-9),
                                                                    z * (1 + 1e-9))},
              n=2, chunk_size=2, store=tmp_path / "s.nc", overloads_g=[0.0], metrics=metrics,
              **SIM)
    assert r.complete and not np.any(r.status != 1)
    direct = jg.summarize(rolling_response, model)  # the same maneuver: level flight, 0 g
    assert set(metrics) <= set(r.metrics)
    assert all(np.all(np.isfinite(r.metrics[nm])) for nm in metrics)
    # the metrics that are not zero by symmetry (no helix: no axial loads; constant mesh
    # stiffness: no stiffness lines), per mesh and per bearing by name
    check = [f"mesh_{m}_{k}" for m in ("m1", "m2")
             for k in ("force_normal_mean", "force_normal_std", "dte_std", "dte_fm_amp",
                       "center_distance_offset_mean")]
    check += [f"bearing_{b.name}_{k}" for b in model.bearings
              for k in ("x_mean", "y_mean", "radial_mean", "radial_p2p", "angle_deg", *LIFE)]
    for nm in check:
        assert r.metrics[nm][:, 0] == pytest.approx(float(direct[nm]), rel=1e-6), nm
    for i, nm in enumerate([b.name for b in model.bearings], start=1):
        for k in ("radial_mean", "L10h"):
            np.testing.assert_array_equal(r.metrics[f"bearing_{nm}_{k}"],
                                          r.metrics[f"bearing{i}_{k}"])


@pytest.fixture(scope="module")
def box_model():
    return build_train(_with_te(idler_train(casing=idler_box_casing())))


def _casing_dofs(model):
    c = model.substructures[-1]
    return c, np.arange(model.offsets[-1], model.offsets[-1] + c.n_dof)


@pytest.mark.slow
def test_train_on_a_flexible_casing_bores_balance_and_stiff_limit(box_model):
    """A box casing with one bore per bearing: at the static equilibrium the casing's elastic
    force at each bore is the load its bearing puts on it (zero at the measurement node), the
    hand statics hold, and scaling the casing's modulus by s = 10, 100, 1000 brings the shafts'
    static displacements to the rigid-ground ones as 1/s: the misfit (largest shaft translation
    difference over the largest translation) falls 10x per decade within 5 % and is below
    1e-3 at s = 1000 (measured 0.444, 0.0446, 0.00447, 0.000448). Measured 58 s (+ 50 s the
    casing build) at load 18."""
    model = box_model
    q = np.asarray(jg.static_equilibrium(model, NO_GRAVITY))
    assert _idler_hand_statics(model, q, lambda b, q: _bearing_force(b, q)[0]) < 1e-9
    casing, cd = _casing_dofs(model)
    f_el = np.asarray(casing.stiffness) @ q[cd]  # the casing's elastic force at its nodes
    scale = max(np.abs(_bearing_force(b, q)[0][:3]).max() for b in model.bearings)
    seen = set()
    for b in model.bearings:
        rows = np.asarray(b.casing_dofs) - model.offsets[-1]
        assert f_el[rows] == pytest.approx(_bearing_force(b, q)[0], abs=1e-8 * scale), b.name
        seen |= set(rows.tolist())
    rest = np.setdiff1d(np.arange(casing.n_dof), sorted(seen))  # the measurement node
    assert rest.size == 6 and np.max(np.abs(f_el[rest])) < 1e-8 * scale

    rigid = build_train(idler_train())
    q_r = np.asarray(jg.static_equilibrium(rigid, NO_GRAVITY))
    n_sh = model.offsets[-1]
    assert rigid.mass_matrix().shape[0] == n_sh  # the same shaft DOFs, the casing's after
    tr = np.asarray([d for d in range(n_sh) if d % 6 < 3])  # shaft node translations

    def misfit(qq):
        return np.max(np.abs(qq[tr] - q_r[tr])) / np.max(np.abs(q_r[tr]))

    E = model.substructures[-1].E
    d = [misfit(q)]
    for s in (10.0, 100.0, 1000.0):
        stiff = eqx.tree_at(lambda m: m.substructures[-1].E, model, E * s)
        d.append(misfit(np.asarray(jg.static_equilibrium(stiff, NO_GRAVITY))))
    print("misfit to rigid ground at casing modulus x 1, 10, 100, 1000:", d)
    assert d[0] > 1e-2  # the casing's compliance matters at its own modulus
    for a, b in itertools.pairwise(d[1:]):  # s = 10 -> 100 -> 1000
        assert a / b == pytest.approx(10.0, rel=0.05)
    assert d[3] < 1e-3


@pytest.mark.slow
def test_train_on_a_flexible_casing_casing_acceleration(box_model):
    """The casing measurement node's acceleration of a train on a box casing: its summary
    (`casing_accel_x_*`) is that of the response's acceleration, which is the time derivative
    of the node's velocity (central differences at 4x the default sample rate: within 1 % of
    its RMS; measured 0.08 %), and not zero. Measured 91 s (simulate compile) at load 19."""
    model = box_model
    res = jg.simulate(model, NO_GRAVITY, duration=0.012, transient=0.004,
                      sample_rate=4 * model.settings.sample_rate)
    out = jg.summarize(res, model)
    a = np.asarray(res.accel_measurement[:, 0])
    ts = np.asarray(res.ts)
    assert float(out["casing_accel_x_rms"]) == pytest.approx(np.sqrt(np.mean(a**2)), rel=1e-12)
    assert float(out["casing_accel_x_std"]) > 0.1  # m/s², the meshes shake the casing
    v = np.asarray(res.qdot[:, model.measurement_dofs[0]])
    fd = (v[2:] - v[:-2]) / (ts[2:] - ts[:-2])
    rms = np.sqrt(np.mean((a[1:-1] - np.mean(a)) ** 2))
    err = fd - a[1:-1]
    print("casing accel: rms", rms, "fd misfit rms", np.sqrt(np.mean(err**2)), "max",
          np.max(np.abs(err)), "accel std", float(out["casing_accel_x_std"]))
    assert np.sqrt(np.mean(err**2)) < 0.01 * rms
    assert "bearing_i_bearing3_radial_mean" in out and "mesh_m2_dte_rms" in out
