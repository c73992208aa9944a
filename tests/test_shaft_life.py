"""The bearing-life constraint of shaft design (jaxgear.design.BearingLife, docs/shaft-design.md).

Fast tier: bad input fails with one line; a linear-bearing model is refused at construction
of the objective. Slow tier: the gradient of the constraint with respect to a bearing
position, through the JAX shaft rebuild, the simulation and the ISO 281 life of the rolling
bearings, against a central finite difference of a full NumPy rebuild and re-simulation.
"""

import dataclasses

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

import jaxgear as jg
from jaxgear import geometry as geo

SETTINGS = {"duration": 1 / 575.0, "transient": 0.001, "sample_rate": 25600.0,
            "stepsize_controller": dfx.ConstantStepSize()}


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((["bearing0"],), "bearing 'bearing0' must be a 1-based number"),
        (([0],), "bearing 0 must be a 1-based number"),
        (((),), "bearings is empty"),
        (([1], -5.0), "limit=-5.0 must be > 0 hours"),
        (([1], None, 0.0), "relative=0.0 must be > 0"),
        (([1], None, 1.0, "L50h"), "metric='L50h' must be 'L10h' or 'L10r'"),
    ],
)
def test_bad_life_constraint(args, match):
    with pytest.raises(ValueError, match=match):
        jg.BearingLife(*args)


def test_life_constraint_value_and_linear_bearings(agb_coarse):
    """g = max(L_lim / L) - 1 over bearings and maneuvers; the limit relative to the baseline's
    shortest life; a linear bearing has no life and is refused."""
    from types import SimpleNamespace

    c = jg.BearingLife(["bearing1", 3], limit=100.0)
    assert c.metric_names() == ("bearing1_L10h", "bearing3_L10h")
    pt = SimpleNamespace(summary={"bearing1_L10h": jnp.asarray([400.0, 80.0]),
                                  "bearing3_L10h": jnp.asarray([200.0, 250.0])},
                         baseline={"bearing1_L10h": jnp.asarray([500.0, 160.0]),
                                   "bearing3_L10h": jnp.asarray([900.0, 300.0])})
    assert float(c(pt)) == pytest.approx(100.0 / 80.0 - 1.0, rel=1e-14)
    rel = jg.BearingLife([1, 3], relative=0.5)
    assert float(rel(pt)) == pytest.approx(0.5 * 160.0 / 80.0 - 1.0, rel=1e-14)
    model = agb_coarse[1]
    with pytest.raises(ValueError, match="bearing1 is a linear bearing and has no life"):
        c.check(model)
    with pytest.raises(ValueError, match="bearing7 does not exist"):
        jg.BearingLife(7).check(model)


@pytest.mark.slow
def test_life_constraint_gradient_against_full_rebuild():
    """d g / d bearing1.z of `BearingLife([1], 100 h)` at +10 g, forward mode through
    ShaftDesignObjective.terms (the JAX shaft rebuild, the simulation, the ISO 281 life),
    against the central difference (h = 50 µm) of fresh NumPy builds and re-simulations;
    relative tolerance 1e-3 (a mean-load quantity).

    The model is kept small for the slow tier's budget: the AGB on rigid ground, bearing 1 the
    rolling (6308 ball) bearing of the rolling-bearing case and bearings 2-4 the linear ones,
    a constant-step window of 1 ms transient + 1/575 s kept. The two rebuilt models have
    the nominal one's shapes, so their simulations reuse the objective's compiled baseline
    function (`ShaftDesignObjective(...).baseline_summary`): only the forward and the tangent
    simulations compile. Measured 103, 110 and 147 s (three runs, load average 5 on 2 shared
    cores); before, with the 40 mm casing, four rolling bearings, a 2 ms + 2/575 s window and
    a separately compiled re-simulation: 363-454 s."""
    rolling, linear = jg.cases.agb_rolling(), jg.cases.agb_linear()
    case = dataclasses.replace(rolling, casing=jg.RigidCasing(),
                               bearings=(rolling.bearings[0], *linear.bearings[1:]))
    model = jg.build(case)
    name = "bearing1.z"
    key = geo.geometry_keys(model, name)
    p0 = geo.nominal_value(model, key)
    design = jg.BoundedDesign([name], [p0 - 0.01], [p0 + 0.01])
    con = jg.BearingLife([1], limit=100.0)
    with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
        def objective(m, **adjoint):
            return jg.ShaftDesignObjective(m, design, [10.0], constraints=[con], **adjoint,
                                           **SETTINGS)

        obj = objective(model, adjoint=dfx.ForwardMode())
        z0 = design.from_params({name: p0})
        g0, dg = eqx.filter_jit(jax.jvp)(lambda z: obj.terms(z)[con.label], (z0,), (jnp.ones(1),))
        dp = jax.jvp(lambda z: design.to_params(z)[name], (z0,), (jnp.ones(1),))[1]
        ad = float(dg) / float(dp)
        h = 5e-5
        gs = []
        for s in (1, -1):
            m = dataclasses.replace(geo.fresh_build(model, {key: p0 + s * h}), case=model.case)
            out = objective(m).baseline_summary
            gs.append(max(100.0 / float(out[k][0]) for k in con.metric_names()) - 1.0)
    fd = (gs[0] - gs[1]) / (2 * h)
    # the constraint is violated at the nominal design (a short life at 10 g) and moving the
    # bearing changes it: a real effect
    assert float(g0) > 0 and abs(fd) > 1.0
    assert abs(ad - fd) <= 1e-3 * abs(fd), (ad, fd)
