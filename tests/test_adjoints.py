"""Other diffrax adjoints through `jg.simulate` (the reduced system reaches the vector field
through diffrax's `args`, a pytree of arrays): `ForwardMode` (`jax.jacfwd`) gives the gradient
of a summary metric that the default `RecursiveCheckpointAdjoint` gives; `BacksolveAdjoint`
(continuous adjoint, solved backwards in time) agrees with it to the integration error; and the static equilibrium's one entry point raises or returns its result
code.

The model is the coarse AGB stage on rigid ground (no casing: 72 DOFs, the smallest model of
the built-in geometry) over 3 ms.
"""

import dataclasses
import pathlib

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg

DATA = pathlib.Path(__file__).parent / "data"
KW = {"duration": 0.002, "transient": 0.001}


@pytest.fixture(scope="module")
def rigid():
    case = jg.load_case(DATA / "agb_coarse_reference_case.toml")
    return jg.build(dataclasses.replace(case, casing=jg.RigidCasing()))


def _metric(model, c_m, adjoint, controller=None):
    m = eqx.tree_at(lambda m: m.mesh.mesh.c_m, model, c_m)
    res = jg.simulate(m, jg.LevelFlight(20 * jg.G0), adjoint=adjoint,
                      stepsize_controller=controller, **KW)
    return jg.summarize(res)["dte_std"]


@pytest.mark.slow
def test_forward_mode_equals_reverse_mode(rigid):
    # both differentiate the same discrete solve (same step sequence): equal to round-off
    c0 = rigid.mesh.mesh.c_m
    rev = jax.grad(_metric, argnums=1)(rigid, c0, dfx.RecursiveCheckpointAdjoint())
    fwd = jax.jacfwd(_metric, argnums=1)(rigid, c0, dfx.ForwardMode())
    assert float(rev) < 0.0  # more mesh damping, less DTE fluctuation
    np.testing.assert_allclose(float(fwd), float(rev), rtol=1e-8)


@pytest.mark.slow
def test_backsolve_adjoint_agrees_with_the_default(rigid):
    """BacksolveAdjoint integrates the continuous adjoint equations backwards with its own
    adaptive steps, so its gradient may differ from the exact derivative of the forward
    discretisation (RecursiveCheckpointAdjoint) by the integration error of the two solves,
    O(rtol) of the state; for this fluctuation metric (a DTE standard deviation, gradient
    ~1e-12) measured 2.0e-3 relative at rtol = atol = 1e-5 (and 2.4e-6 for the final state at a
    constant step of T_m/256). The test asserts 1e-2. (The default solver steps the augmented state through the term's
    own control and product; stepping it as dt * f gave ~200x the gradient.)"""
    c0 = rigid.mesh.mesh.c_m
    pid = dfx.PIDController(rtol=1e-5, atol=1e-5, pcoeff=0.3, icoeff=0.4,
                            dtmax=0.25 / rigid.f_mesh)
    ref = jax.grad(_metric, argnums=1)(rigid, c0, dfx.RecursiveCheckpointAdjoint(), pid)
    # the backward solve uses the forward solve's controller
    bs = jax.grad(_metric, argnums=1)(rigid, c0, dfx.BacksolveAdjoint(), pid)
    assert np.isfinite(float(bs)) and float(ref) < 0.0
    assert abs(float(bs) / float(ref) - 1.0) < 1e-2  # measured 2.0e-3


@pytest.mark.slow  # three compilations of the static solve (~20 s on a quiet machine)
def test_static_equilibrium_throw_or_result(rigid):
    man = jg.LevelFlight(20 * jg.G0)
    q = jg.static_equilibrium(rigid, man)
    q2, ok = jg.static_equilibrium(rigid, man, throw=False)
    assert ok == jg.RESULTS.successful
    np.testing.assert_array_equal(np.asarray(q2), np.asarray(q))
    # no Newton step allowed: not converged, reported or raised (the one implementation)
    q3, bad = jg.static_equilibrium(rigid, man, max_steps=0, throw=False)
    assert bad == jg.RESULTS.static_equilibrium_failed
    assert q3.shape == q.shape
    with pytest.raises(Exception, match="static equilibrium did not converge"):
        jax.block_until_ready(jg.static_equilibrium(rigid, man, max_steps=0))
    assert jnp.all(jnp.isfinite(q))
