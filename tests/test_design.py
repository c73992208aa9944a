"""Design optimisation (jaxgear/design.py): bounds map, smooth max, monotone L-BFGS, re-simulation.

The optimisation runs on the AGB case (casing 40 mm) over the radial stiffness of the four
bearings, minimising the log-sum-exp worst case of the DTE RMS over a −50/0/+50 g envelope plus
a linear stiffness penalty, with a constant solver step (dt = 0.02 / f_m, so each objective
evaluation is cheap and smooth). The optimum is then rebuilt from a Case (new Ritz basis) and
re-simulated from scratch.
"""

import dataclasses

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.design import BoundedDesign, EnvelopeObjective, optimize, smooth_max

NAMES = tuple(f"bearing{i}.k_radial" for i in range(1, 5))
ENVELOPE = (-50.0, 0.0, 50.0)
SETTINGS = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
                "stepsize_controller": dfx.ConstantStepSize()}


def _case():
    case = jg.cases.agb_linear()
    return dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=0.04))


@pytest.fixture(scope="module", autouse=True)
def _allow_rank_promotion():
    # jaxgear/solve.py `_postprocess` adds q_s (n,) to (T, n) (reported to the lead); until it
    # broadcasts explicitly, these tests run with implicit rank promotion allowed
    # (and optax's L-BFGS line search mixes int32 and int64 counters, which strict dtype
    # promotion, set in conftest.py, refuses)
    with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
        yield


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]  # = jg.build(_case()), built once per session (conftest.py)


@pytest.fixture(scope="module")
def run(model):
    # lower bound 3e8 N/m (the baseline is 5e8): at 1e8 N/m and ±50 g the journals move about
    # 150 µm, the centre-distance offset leaves the ±0.06 m_n range the mesh model is fitted
    # over, and the re-simulation (rightly) fails with RESULTS.center_distance_out_of_range
    design = BoundedDesign(NAMES, [3e8] * 4, [5e9] * 4)
    obj = EnvelopeObjective(model, design, ENVELOPE, metric="dte_std", temperature=0.02,
                            penalty=0.02, **SETTINGS)
    return obj, optimize(obj, steps=4)


def test_smooth_max_bounds():
    x = jnp.array([0.3, 1.0, 0.9])
    for tau in (0.1, 0.01, 0.001):
        s = float(smooth_max(x, tau))
        assert 1.0 <= s <= 1.0 + tau * np.log(3) + 1e-15


def test_bounds_map_roundtrip():
    d = BoundedDesign(("a", "b"), [1.0, 10.0], [100.0, 1e4])
    z = jnp.array([-3.0, 2.0])
    p = d.to_params(z)
    assert 1.0 < float(p["a"]) < 100.0 and 10.0 < float(p["b"]) < 1e4
    np.testing.assert_allclose(np.asarray(d.from_params(p)), np.asarray(z), rtol=1e-12)
    # z = 0 is the geometric mean of the bounds
    np.testing.assert_allclose(float(d.to_params(jnp.zeros(2))["b"]), np.sqrt(10.0 * 1e4))


@pytest.mark.slow  # 4 L-BFGS steps through the solve (minutes)
def test_optimiser_decreases_objective_monotonically(run):
    obj, res = run
    h = np.asarray(res.history)
    assert len(h) >= 3, f"only {len(h) - 1} accepted steps ({res.stopped})"
    assert np.all(np.diff(h) < 0), h
    assert h[-1] < h[0] - 1e-3, h
    # the history starts at the baseline design and its objective
    base = obj.design.from_params(dict(zip(NAMES, obj.baseline)))
    np.testing.assert_allclose(h[0], float(obj(base)), rtol=1e-10)
    lo, hi = np.asarray(obj.design.lower), np.asarray(obj.design.upper)
    assert np.all((np.asarray(res.params_history) > lo) & (np.asarray(res.params_history) < hi))


@pytest.mark.slow  # 4 L-BFGS steps through the solve (minutes)
def test_resimulated_optimum_matches_reported_gain(run):
    obj, res = run
    f_opt = np.asarray(obj.metrics(res.z))
    f_base = np.asarray(obj.metrics(obj.design.from_params(dict(zip(NAMES, obj.baseline)))))
    gain = 1.0 - f_opt.max() / f_base.max()  # reported reduction of the worst case
    assert gain > 0.0
    # from scratch: a Case with the optimal stiffnesses, rebuilt (new Ritz basis), re-simulated
    case = _case()
    k = {n: float(res.params[n]) for n in NAMES}
    bearings = tuple(dataclasses.replace(b, k_radial=k[f"{b.name}.k_radial"]) for b in case.bearings)
    model_opt = jg.build(dataclasses.replace(case, bearings=bearings))
    sw_opt = jg.sweep(model_opt, accel_g=jnp.asarray(ENVELOPE), keep_responses=False, **SETTINGS)
    sw_base = jg.sweep(obj.model, accel_g=jnp.asarray(ENVELOPE), keep_responses=False, **SETTINGS)
    f_re = np.asarray(sw_opt.summary["dte_std"])
    f_re_base = np.asarray(sw_base.summary["dte_std"])
    np.testing.assert_allclose(f_re_base, f_base, rtol=1e-9)
    gain_re = 1.0 - f_re.max() / f_re_base.max()
    # the optimiser's model keeps the baseline Ritz basis (held fixed, docs/equations.md); the
    # rebuilt one has the optimum's basis: the gains agree to 1 % of the worst-case metric
    assert gain_re > 0.5 * gain and abs(gain_re - gain) < 0.01, (gain, gain_re)


def test_bad_design_input(model):
    with pytest.raises(ValueError, match="0 < lower < upper"):
        BoundedDesign(("bearing1.k_radial",), [2e9], [1e9])
    with pytest.raises(ValueError, match="one bound per name"):
        BoundedDesign(("bearing1.k_radial", "bearing2.k_radial"), [1e8], [1e9])
    d = BoundedDesign(("overload",), [1.0], [2.0])
    with pytest.raises(ValueError, match="'overload' is the envelope"):
        EnvelopeObjective(model, d, ENVELOPE, **SETTINGS)
    d = BoundedDesign(NAMES[:1], [1e8], [1e9])
    with pytest.raises(ValueError, match="temperature=0"):
        EnvelopeObjective(model, d, ENVELOPE, temperature=0.0, **SETTINGS)
    with pytest.raises(ValueError, match="unknown metric 'dte'"):
        EnvelopeObjective(model, d, ENVELOPE, metric="dte", **SETTINGS)
