"""Rolling bearings in the gearbox (slow tier, docs/bearings.md): the static equilibrium
solves them with the mesh (element loads sum to the bearing loads, bearing loads to the
applied load), gradients of the static L10h w.r.t. clearance and overload against finite
differences, the mission life, a short simulation with the life metrics, the per-maneuver
basis."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference

import jaxgear as jg

pytestmark = pytest.mark.slow


def _rolling(case, clearance=10e-6):
    """Locating ball bearings (6308 / 6310) at bearings 1 and 4, NU rollers at 2 and 3."""
    bs = case.bearings

    def rb(b, desig, cls=jg.BallBearing, c=clearance):
        return cls(name=b.name, shaft=b.shaft, shaft_node=b.shaft_node,
                   casing_node=b.casing_node, designation=desig, clearance=c)

    new = (rb(bs[0], "6308"), rb(bs[1], "NU208", jg.RollerBearing, 2 * clearance),
           rb(bs[2], "NU210", jg.RollerBearing, 2 * clearance), rb(bs[3], "6310"))
    return dataclasses.replace(case, bearings=new)


@pytest.fixture(scope="module")
def rigid():
    case = jg.cases.agb()
    case = _rolling(dataclasses.replace(case, casing=jg.RigidCasing()))
    return case, jg.build(case)


def _shaft_mass(model, k):
    s = model.substructures[k]
    return float((s.R.T @ s.M @ s.R)[0, 0])


def test_static_loads_sum_to_the_applied_load(rigid):
    _, model = rigid
    man = jg.LevelFlight(jnp.array([20 * jg.G0, 0.0, 5 * jg.G0]))
    a_eff = np.asarray(man.a_eff(0.0))
    q = jg.static_equilibrium(model, man)
    z = jnp.zeros_like(q)
    F = np.stack([np.asarray(b.load(q, z)) for b in model.bearings])
    m_tot = _shaft_mass(model, 0) + _shaft_mass(model, 1)
    # rigid ground: the bearings carry the shafts' d'Alembert load (the mesh force is internal)
    np.testing.assert_allclose(F[:, :3].sum(0), -m_tot * a_eff, rtol=0, atol=1e-6 * m_tot * jg.G0)
    # the mesh carries the transmitted torque, the helix puts its axial load on the locating
    # (ball) bearings only
    assert F[1, 2] == 0.0 and F[2, 2] == 0.0 and abs(F[0, 2]) > 5e3
    # each bearing's load is the sum of its element loads along their contact normals
    for b, Fb in zip(model.bearings, F):
        x, _ = b.relative(q, z)
        Q = np.asarray(b.element_loads(x, 0.0))
        psi = np.asarray(b.angles(0.0))
        if b.kind == "ball":
            _delta, G, _ = b.contacts(x, 0.0)
            ca, sa = np.asarray(G[:, 0] / np.cos(psi)), np.asarray(G[:, 2])
        else:
            ca, sa = np.ones_like(psi), np.zeros_like(psi)
        S = np.array([np.sum(Q * ca * np.cos(psi)), np.sum(Q * ca * np.sin(psi)), np.sum(Q * sa)])
        # plus the residual stiffness in parallel (docs/bearings.md), a 1e-4 share
        res = np.asarray(b.K_res[:3] * x[:3])
        np.testing.assert_allclose(S + res, Fb[:3], rtol=1e-9, atol=1e-9 * np.abs(Fb).max())
        assert np.all(np.abs(res) <= 1e-3 * np.abs(Fb).max())
        assert Q.max() > 0
        if b.kind == "roller":  # radial load only: a load zone, contact lost elsewhere
            assert (Q < 1e-6 * Q.max()).any()


def test_static_L10h_gradients_against_finite_differences(rigid):
    _, model = rigid
    def L10h(c, g):
        m = eqx.tree_at(lambda m: [m.bearings[i].clearance for i in range(4)], model,
                        [c, 2 * c, 2 * c, c])
        out = jg.static_life(m, jg.LevelFlight(jnp.stack([g * jg.G0, 0.0, 0.0])))
        return out["bearing1_L10h"] + out["bearing3_L10h"]

    f = jax.jit(L10h)
    c0, g0 = 5e-6, 10.0
    gc, gg = jax.jit(jax.grad(L10h, argnums=(0, 1)))(jnp.asarray(c0), jnp.asarray(g0))
    fdc = central_difference(lambda c: float(f(jnp.asarray(c), jnp.asarray(g0))), c0, 2e-8)
    fdg = central_difference(lambda g: float(f(jnp.asarray(c0), jnp.asarray(g))), g0, 1e-3)
    assert abs(float(gc)) > 0 and abs(float(gg)) > 0
    np.testing.assert_allclose(float(gc), fdc, rtol=1e-3)
    np.testing.assert_allclose(float(gg), fdg, rtol=1e-4)


def test_mission_life_is_palmgren_miner(rigid):
    _, model = rigid
    segs = [("cruise", jg.LevelFlight(0.0), 9.0), ("turn_3g", jg.LevelFlight(3 * jg.G0), 1.0)]
    out = jg.mission_life(model, segs)
    for i in (1, 2, 3, 4):
        L1, L2 = float(out[f"cruise.bearing{i}_L10h"]), float(out[f"turn_3g.bearing{i}_L10h"])
        np.testing.assert_allclose(float(out[f"bearing{i}_L10h_mission"]),
                                   1.0 / (0.9 / L1 + 0.1 / L2), rtol=1e-12)
        assert min(L1, L2) <= float(out[f"bearing{i}_L10h_mission"]) <= max(L1, L2)
    with pytest.raises(ValueError, match="duration"):
        jg.mission_life(model, [("x", jg.LevelFlight(0.0), -1.0)])


def test_simulate_with_rolling_bearings_and_life_metrics(rigid):
    _, model = rigid
    res = jg.simulate(model, jg.LevelFlight(10 * jg.G0), duration=0.004, transient=0.002)
    assert res.result == jg.RESULTS.successful
    m = jg.life_metrics(model, res)
    summ = jg.summarize(res, model)
    assert list(summ)[: len(jg.SUMMARY_NAMES)] == list(jg.SUMMARY_NAMES)
    assert all(float(summ[k]) == float(v) for k, v in m.items())
    assert "bearing1_L10h" not in jg.summarize(res)
    s = jg.static_life(model, jg.LevelFlight(10 * jg.G0))
    for i in (1, 2, 3, 4):
        for k in ("L10h", "L10r", "contact_stress_max"):
            assert np.isfinite(float(m[f"bearing{i}_{k}"]))
        # the dynamic mean life is near the static one (small vibration about the state)
        np.testing.assert_allclose(float(m[f"bearing{i}_L10h"]), float(s[f"bearing{i}_L10h"]),
                                   rtol=0.05)
    # Hertz pressures of a loaded aerospace bearing: 1–4 GPa
    assert 1e9 < float(m["bearing1_contact_stress_max"]) < 4e9


def test_mission_command(rigid, tmp_path, capsys):
    from jaxgear import cli

    case, model = rigid
    cp, mp = tmp_path / "case.toml", tmp_path / "mission.toml"
    jg.save_case(case, cp)
    mp.write_text("[[segment]]\nname = 'cruise'\nhours = 9\n\n[[segment]]\nname = 'turn'\n"
                  "hours = 1\nload_factor_g = [0.0, 2.0, 0.0]\n")
    assert cli.main(["mission", str(cp), str(mp)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:2] == ["segment", "hours"] and out[-1].split()[0] == "mission"
    ref = jg.mission_life(model, [("cruise", jg.LevelFlight(0.0), 9.0),
                                  ("turn", jg.LevelFlight(jnp.array([0.0, 2 * jg.G0, 0.0])), 1.0)])
    np.testing.assert_allclose(float(out[-1].split()[2]), float(ref["bearing1_L10h_mission"]),
                               rtol=1e-3)
