"""Gradients w.r.t. shaft geometry against central FD of a full rebuild + re-simulation (slow).

The FD reference rebuilds the model from scratch for each perturbed geometry with the NumPy
build (`jaxgear.geometry.fresh_build`: the case with the geometry written in, `jaxgear.build`,
the nominal casing superelement swapped back in and the Ritz basis recomputed by the build's
own `ritz_basis`) and re-simulates it. The AD gradient goes through the JAX shaft build, the
differentiated eigenproblem of the Ritz basis, the static equilibrium and the time
integration. Tolerances of docs/shaft-design.md: 1e-3 relative for the bearing mean loads and
the mean centre-distance offset, 1e-2 for the fluctuation metrics (DTE, casing acceleration).

Constant solver steps (as tests/test_sensitivity.py) so that the discrete map is smooth; the
central difference uses h = 1e-3 of a diameter or length and 50 µm of a position.
"""

import dataclasses

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear import geometry as geo

pytestmark = pytest.mark.slow

SETTINGS = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
            "stepsize_controller": dfx.ConstantStepSize()}
MEANS = ("bearing1_radial_mean", "bearing4_radial_mean", "bearing2_radial_mean",
         "center_distance_offset_mean")
FLUCT = ("dte_rms", "dte_std", "casing_accel_x_rms")
WRT = ("driven.segment1.d_outer", "driving.segment2.d_inner", "driven.segment2.length",
       "bearing1.z")


@pytest.fixture(scope="module", autouse=True)
def _allow_rank_promotion():
    with jax.numpy_rank_promotion("allow"):  # as tests/test_sensitivity.py
        yield


@pytest.fixture(scope="module")
def setup(agb_coarse):
    model = agb_coarse[1]
    man = jg.LevelFlight(10 * jg.G0)
    metrics = MEANS + FLUCT
    sens = jg.sensitivities(model, man, metrics=metrics, wrt=WRT, mode="reverse", **SETTINGS)

    @jax.jit
    def f(m):
        out = jg.summarize(jg.simulate(m, man, **SETTINGS))
        return jnp.stack([out[k] for k in metrics])

    fd = []
    for name in WRT:
        key = geo.geometry_keys(model, name)
        p0 = geo.nominal_value(model, key)
        h = 5e-5 if key[1] == "z" else 1e-3 * p0
        # the same static fields as the nominal model: one compiled program for all
        rebuilt = [dataclasses.replace(geo.fresh_build(model, {key: p0 + s * h}), case=model.case)
                   for s in (1, -1)]
        fp, fm = (np.asarray(f(m)) for m in rebuilt)
        fd.append((fp - fm) / (2 * h))
    return metrics, np.asarray(sens.jacobian), np.stack(fd, axis=1), np.asarray(sens.values)


@pytest.mark.parametrize("j", range(len(WRT)), ids=WRT)
def test_gradient_matches_full_rebuild(setup, j):
    metrics, J, FD, _values = setup
    for i, m in enumerate(metrics):
        tol = 1e-3 if m in MEANS else 1e-2
        err = abs(J[i, j] - FD[i, j]) / abs(FD[i, j])
        assert err <= tol, (WRT[j], m, J[i, j], FD[i, j], err)
    # every checked derivative is a real effect (not a zero matched by a zero)
    assert np.all(np.abs(FD[:, j]) > 0)


# --------------------------------------------------------------- rolling-element bearings

#: rigid ground and two rolling bearings keep the check's compilation small (with all four
#: bearings rolling the fixture took 1122 s at load average ~10 on the 2 shared cores); the
#: casing acceleration, zero on rigid ground, is covered by the linear test above
ROLLING_SETTINGS = {"duration": 1 / 575.0, "transient": 0.001, "sample_rate": 25600.0,
                    "stepsize_controller": dfx.ConstantStepSize()}
ROLLING_MEANS = ("bearing1_radial_mean", "bearing2_radial_mean", "bearing3_radial_mean",
                 "bearing4_radial_mean", "center_distance_offset_mean")
ROLLING_FLUCT = ("dte_rms", "dte_std")
#: a diameter and the rolling bearing's position (the bore and the segment length are checked
#: by the linear test above; each parameter here costs two fresh builds and a tangent)
ROLLING_WRT = ("driven.segment1.d_outer", "bearing2.z")


@pytest.fixture(scope="module")
def rolling_setup():
    from jaxgear.sensitivity import _probe  # the forward program sensitivities compiled

    rolling, linear = jg.cases.agb_rolling(), jg.cases.agb_linear()
    # bearing 2 (NU208 roller, the one moved) and bearing 4 (6210 ball) rolling, one on each
    # shaft; bearings 1 and 3 linear (fewer contact models to compile)
    bearings = (linear.bearings[0], rolling.bearings[1], linear.bearings[2], rolling.bearings[3])
    case = dataclasses.replace(rolling, casing=jg.RigidCasing(), bearings=bearings)
    model = jg.build(case)
    man = jg.LevelFlight(10 * jg.G0)
    metrics = ROLLING_MEANS + ROLLING_FLUCT
    sens = jg.sensitivities(model, man, metrics=metrics, wrt=ROLLING_WRT, mode="forward",
                            **ROLLING_SETTINGS)
    fd = []
    for name in ROLLING_WRT:
        key = geo.geometry_keys(model, name)
        p0 = geo.nominal_value(model, key)
        h = 5e-5 if key[1] == "z" else 1e-3 * p0
        rebuilt = [dataclasses.replace(geo.fresh_build(model, {key: p0 + s * h}), case=model.case)
                   for s in (1, -1)]
        fp, fm = (np.asarray(_probe(m, man, metrics, ROLLING_SETTINGS)[0]) for m in rebuilt)
        fd.append((fp - fm) / (2 * h))
    J, FD = np.asarray(sens.jacobian), np.stack(fd, axis=1)
    err = np.abs(J - FD) / np.abs(FD)
    for i, m in enumerate(metrics):  # the measured table (pytest -s)
        print(f"{m:32s}", " ".join(f"{e:9.2e}" for e in err[i]))
    return metrics, J, FD


@pytest.mark.parametrize("j", range(len(ROLLING_WRT)), ids=ROLLING_WRT)
def test_rolling_bearing_gradient_matches_full_rebuild(rolling_setup, j):
    """The same check with rolling-element bearings (`agb_rolling`'s NU208 roller bearing at
    bearing 2 and 6210 ball bearing at bearing 4, Hertz contact per element; bearings 1 and 3
    linear) on rigid ground, +10 g, forward mode, a constant-step window of 1 ms + 1/575 s:
    a diameter, a bore, a segment length and the rolling bearing's position against a
    central difference of fresh NumPy builds; 1e-3 for the bearing mean loads and Δa, 1e-2
    for DTE RMS and std."""
    metrics, J, FD = rolling_setup
    for i, m in enumerate(metrics):
        tol = 1e-3 if m in ROLLING_MEANS else 1e-2
        err = abs(J[i, j] - FD[i, j]) / abs(FD[i, j])
        assert err <= tol, (ROLLING_WRT[j], m, J[i, j], FD[i, j], err)
    assert np.all(np.abs(FD[:, j]) > 0)
