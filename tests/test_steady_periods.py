"""The common period of the steady state (docs/steady-state.md#periods): exact from the integer
tooth counts (meshes of an idler train, a compound two-stage train, runouts, a periodic
load), by hand; one-line refusals above `max_periods` naming the length and a way out; and
(slow) steady states of trains and of a gear pair with runouts against long time
integrations."""

import dataclasses
import math
import re
from fractions import Fraction

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from _train_fixtures import idler_train, two_stage_train

import jaxgear as jg
from jaxgear import build_train
from jaxgear.steady import (
    _check_max_periods,
    _common_period,
    _in_mesh_periods,
    _orders,
    _period_message,
    _sources,
    _step_factor,
    _train_topology,
    excitation_periods,
    speed_orders,
    without_runouts,
)

IDLER = (23, 41, 57)
STAGES = (20, 40, 25, 50)  # counter shaft at 1/2, stage 2 mesh order 25/2: 8 stage-1 periods


def with_runouts(model, which, e=5e-6):
    """`model` with TE and backlash runouts `e` on the gears `which`: (mesh index, 1 | 2)."""
    for k, side in which:
        def get(m, k=k):
            return m.mesh.mesh if k == 0 else m.extra_meshes[k - 1].mesh

        def pick(m, get=get, side=side):
            g = get(m)
            return (getattr(g.error, f"runout{side}"), getattr(g.backlash, f"runout{side}"))

        model = eqx.tree_at(pick, model, (jnp.asarray(e), jnp.asarray(0.1 * e)))
    return model


def test_common_period_arithmetic():
    # periods q/p of the orders p/q: lcm(q)/gcd(p) input revolutions
    assert _common_period([Fraction(23), Fraction(575, 57)]) == Fraction(57, 23)
    assert _common_period([Fraction(20), Fraction(25, 2)]) == Fraction(2, 5)
    assert _common_period([Fraction(20), Fraction(1), Fraction(1, 2)]) == 2


def _periods_of(train, runouts=(), maneuver=None, where="steady_state"):
    """The sources and the common period (in first-mesh periods) of `train` with runouts on
    the gears `runouts` ((mesh index, 1 | 2)), from its tooth counts (no build)."""
    top = _train_topology(train)
    flags = [((k, 1) in runouts, (k, 2) in runouts) for k in range(len(top))]
    src = _sources(top, flags, False, maneuver, where)
    return src, _in_mesh_periods(src)


def test_idler_train_period_by_hand():
    z1, zi, z3 = IDLER
    t = idler_train(teeth=IDLER)
    _, meshes = _orders(_train_topology(t))
    assert meshes == {"m1": z1, "m2": z1}  # the meshes of one idler: one mesh frequency
    assert _periods_of(t)[1] == 1
    # a runout on a gear of z teeth repeats every z mesh periods (one turn of that gear)
    assert _periods_of(t, [(0, 1)])[1] == z1
    assert _periods_of(t, [(1, 1)])[1] == zi  # the idler, via mesh 2
    assert _periods_of(t, [(0, 1), (0, 2), (1, 2)])[1] == math.lcm(z1, zi, z3) == z1 * zi * z3
    # a periodic input torque of order k = p/q: z1 q / gcd(p, z1) mesh periods
    man = jg.PeriodicLoad(jg.LevelFlight(), 10.0, order=3.5)
    assert _periods_of(t, maneuver=man)[1] == z1 * 2 // math.gcd(7, z1)


def test_compound_train_period_by_hand():
    z1, z2, z3, z4 = STAGES
    t = two_stage_train(teeth=STAGES)
    shafts, meshes = _orders(_train_topology(t), ("input", "counter", "output"))
    assert shafts == {"input": 1, "counter": Fraction(-z1, z2),
                      "output": Fraction(z1 * z3, z2 * z4)}
    assert list(shafts) == ["input", "counter", "output"]
    assert meshes == {"stage1": z1, "stage2": Fraction(z1 * z3, z2)}
    # stage 2's mesh period is 8/5 of stage 1's: 8 stage-1 (5 stage-2) mesh periods
    assert _periods_of(t)[1] == 8
    # the output turns once per 4 input turns = 80 stage-1 mesh periods
    assert _periods_of(t, [(1, 2)])[1] == 80
    # the counter shaft once per 2 input turns = 40, a multiple of 8
    assert _periods_of(t, [(0, 2)])[1] == 40
    # coprime stages (23/57, 25/50): one counter-shaft turn, 57 stage-1 mesh periods
    assert _periods_of(two_stage_train(teeth=(23, 57, 25, 50)))[1] == 57
    # the fixed steps count per period of the faster mesh
    assert _step_factor(meshes) == 1  # stage 2 (12.5 per input turn) is slower
    up = _orders(_train_topology(two_stage_train(teeth=(20, 20, 50, 25))))[1]
    assert _step_factor(up) == Fraction(50, 20)  # stage 2 at 50 per input turn


def test_periods_above_the_cap_refused_in_one_line():
    src, _ = _periods_of(idler_train(teeth=IDLER), [(0, 1), (0, 2), (1, 2)])
    msg = _period_message(src, 64, "steady_state", "93.5 ms")
    assert re.fullmatch(r"steady_state: the excitation repeats only after 53751 mesh periods "
                        r"\(93.5 ms; the common period of mesh m1 .*, mesh m2 .* and the runout "
                        r"of gear g_in on shaft input \(23 teeth\) and .*: the hunting-tooth "
                        r"period\), more than max_periods=64; raise max_periods to 53751 .*"
                        r"runouts='drop' .*periodic over 1 mesh period \(docs.*\)", msg), msg
    assert "\n" not in msg
    t = two_stage_train(teeth=STAGES)
    msg = _period_message(_periods_of(t, [(1, 2)])[0], 40, "speed_sweep", "1 ms")
    assert re.search(r"repeats only after 80 mesh periods .*max_periods=40.*runouts='drop' for "
                     r"the steady state without runouts, periodic over 8 mesh periods", msg)
    # no runouts: the meshes themselves; dropping runouts would not help, so it is not offered
    msg = _period_message(_periods_of(t)[0], 4, "steady_state", "1 ms")
    assert re.search(r"after 8 mesh periods .*common period of mesh stage1 .*raise max_periods "
                     r"to 8 .*tooth counts", msg)
    assert "runouts='drop'" not in msg
    with pytest.raises(ValueError, match="max_periods=0 must be an integer >= 1"):
        _check_max_periods(0, "steady_state")
    with pytest.raises(ValueError, match=r"steady_state: PeriodicLoad order=3.14159.* is not a "
                       r"ratio of small integers"):
        _periods_of(t, maneuver=jg.PeriodicLoad(jg.LevelFlight(), 10.0, order=math.pi))


@pytest.mark.slow
def test_built_trains_periods_and_refusal():
    """The same on built models: without_runouts reaches every mesh, steady_state refuses a
    long period before any solve."""
    idler = build_train(idler_train(teeth=IDLER))
    assert excitation_periods(idler) == 1
    f_in = float(idler.speed) / (2 * math.pi)
    assert [float(v) * f_in for v in speed_orders(idler)[1].values()] == pytest.approx(
        idler.mesh_frequencies, rel=1e-14)
    full = with_runouts(idler, [(0, 1), (0, 2), (1, 2)])
    assert excitation_periods(full) == math.prod(IDLER)
    assert excitation_periods(without_runouts(full)) == 1
    with pytest.raises(ValueError, match=r"repeats only after 53751 mesh periods") as e:
        jg.steady_state(full)
    assert "\n" not in str(e.value)
    two = build_train(two_stage_train(teeth=STAGES))
    assert excitation_periods(two) == 8
    assert excitation_periods(with_runouts(two, [(1, 2)])) == 80
    from jaxgear.steady import _steps

    assert _steps(two, 8, 64) % (8 * 64) == 0


# ------------------------------------------------------------------------ slow: against time


def _tight():
    import diffrax as dfx

    return {"stepsize_controller": dfx.PIDController(rtol=1e-8, atol=1e-8, pcoeff=0.3,
                                                     icoeff=0.4)}


def _compare(model, ss, transient_s, keys):
    """The steady state against a time integration over the same phases (a whole number of
    common periods of transient), to 1e-4 relative on the summary `keys` and the loads."""
    n = ss.n_mesh_periods
    f_m = float(model.mesh.mesh.f_m)
    k = max(1, round(transient_s * f_m / n))
    res = jg.simulate(model, jg.LevelFlight(), transient=k * n / f_m, duration=n / f_m,
                      sample_rate=ss.response.ts.shape[0] * f_m / n, max_steps=4_000_000,
                      **_tight())
    a, b = jg.summarize(ss.response, model=model), jg.summarize(res, model=model)
    for key in keys:
        assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-4), key
    L1, L2 = np.asarray(ss.response.bearing_loads), np.asarray(res.bearing_loads)
    assert L1.shape == L2.shape
    assert np.max(np.abs(L1 - L2)) < 1e-4 * np.max(np.abs(L2))
    return a, b


def _with_te(train_fn, **kw):
    """A train whose meshes have a mesh-order transmission error (the excitation), with the
    modes kept up to 4 kHz (26 for the idler train: a cheaper monodromy matrix)."""
    t = train_fn(**kw)
    meshes = tuple(dataclasses.replace(m, pair=dataclasses.replace(
        m.pair, te_amplitudes=(4e-6, 1e-6), te_phases=(0.0, 0.5))) for m in t.meshes)
    return dataclasses.replace(t, meshes=meshes, settings=dataclasses.replace(
        t.settings, cutoff_frequency=4000.0))


@pytest.mark.slow
@pytest.mark.parametrize("which", ["idler", "two_stage"])
def test_train_steady_state_equals_a_long_time_integration(which):
    if which == "idler":
        model = build_train(_with_te(idler_train, teeth=IDLER))
        names, n_expected = ("m1", "m2"), 1
    else:
        model = build_train(_with_te(two_stage_train, teeth=STAGES))
        names, n_expected = ("stage1", "stage2"), 8
    ss = jg.steady_state(model)
    assert bool(ss.converged) and bool(ss.stable) and ss.n_mesh_periods == n_expected
    keys = ["dte_rms", *(f"mesh_{m}_dte_rms" for m in names),
            *(f"bearing_{b.name}_radial_mean" for b in model.bearings)]
    # the slowest multiplier is 0.964 per mesh period: after 0.12 s (69 periods) the
    # transient is below 1e-5 of the bearing loads (measured 2.6e-6 and 3.6e-6; 6e-8 and the
    # p2p values to 1e-5 after 0.3 s)
    _compare(model, ss, 0.12, keys)
    for m in names:  # the metrics name every mesh and bearing
        assert float(ss.metrics[f"mesh_{m}_dte_rms"]) > 0
    assert set(ss.metrics) >= {f"bearing_{b.name}_radial_amp" for b in model.bearings}


@pytest.mark.slow
def test_gear_pair_with_runouts_over_the_hunting_tooth_period():
    """A 20/40 pair (the centrifuge rig's gears re-toothed, with its runouts on both gears):
    the common period is lcm(20, 40) = 40 mesh periods (two pinion turns, one wheel turn;
    coprime 20/41 would give 820), shot over directly and compared with a long time
    integration."""
    case = jg.cases.centrifuge_rig_linear()
    gp = dataclasses.replace(case.gear_pair, teeth1=20, teeth2=40, center_distance=0.0,
                             stiffness_model="iso6336", runout1=6e-6, runout2=4e-6)
    case = dataclasses.replace(case, casing=jg.RigidCasing(), gear_pair=gp)
    model = jg.build(case)
    assert excitation_periods(model) == 40
    ss = jg.steady_state(model)
    assert bool(ss.converged) and bool(ss.stable) and ss.n_mesh_periods == 40
    # the multipliers over the 40 periods are ~2e-6: two common periods (0.16 s) of transient
    # are plenty (measured after 0.32 s: 3e-9 on the DTE RMS, 3e-6 on the loads)
    _compare(model, ss, 0.16, ["dte_rms", "dte_std", "bearing1_radial_mean",
                               "bearing3_radial_mean"])
    # the runouts are there: over the 40-period window (one wheel turn) the DTE carries the
    # wheel's once-per-turn line (bin 1) and the pinion's (bin 2) with the mesh line's harmonics
    dte = np.asarray(ss.response.mesh["dte"])
    spec = np.abs(np.fft.rfft(dte - dte.mean()))
    assert spec[1] > 0.1 * spec.max() and spec[2] > 0.1 * spec.max()
    assert spec[3] < 1e-3 * spec.max()  # nothing between the shaft orders
