"""Vectorised sweeps (DESIGN.md): a vmapped sweep equals separate simulations.

With a fixed step size the batched and the unbatched programs take the same steps, so they
agree to accumulated round-off: ~300 steps of a lightly damped oscillator, each rounding the
batched and the unbatched matrix products differently, give differences of ~1e-8 of a signal's
peak (measured); the test allows 1e-7. With the adaptive default they agree only to
the solver tolerance: rounding differences between the batched and unbatched matrix products
can flip a step acceptance, after which the trajectories differ at the tolerance level.
"""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg

import diffrax as dfx

SIM = dict(duration=0.005, transient=0.005, sample_rate=25600.0,
           stepsize_controller=dfx.ConstantStepSize())
ACCEL_G = (-5.0, 0.0, 5.0)


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]  # 40 mm casing, built once per session (conftest.py)


def test_sweep_equals_separate_simulations(model):
    sw = jg.sweep(model, accel_g=jnp.array(ACCEL_G), **SIM)
    np.testing.assert_array_equal(np.asarray(sw.overload_g), ACCEL_G)
    assert set(sw.summary) == set(jg.SUMMARY_NAMES)
    for i, a in enumerate(ACCEL_G):
        res = jg.simulate(model, jg.LevelFlight(a * jg.G0), **SIM)
        one = jax.tree_util.tree_map(lambda x: x[i], sw.responses)
        for name in ("q", "qdot", "bearing_loads", "accel_measurement"):
            np.testing.assert_allclose(np.asarray(getattr(one, name)), np.asarray(getattr(res, name)),
                                       rtol=0, atol=1e-7 * float(jnp.max(jnp.abs(getattr(res, name)))))
        summ = jg.summarize(res)
        for k in jg.SUMMARY_NAMES:
            np.testing.assert_allclose(float(sw.summary[k][i]), float(summ[k]), rtol=1e-6,
                                       atol=1e-12, err_msg=k)


def test_sweep_argument_errors(model):
    with pytest.raises(ValueError, match="exactly one of accel_g or maneuvers"):
        jg.sweep(model)
