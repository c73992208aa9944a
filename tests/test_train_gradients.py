"""Sensitivities and design on a gear train: the built-in accessory train (its meshes on the
ISO 6336 constant stiffness for a fast build; shafts, bearings, layout and operating point
unchanged), a constant solver step (dt = 0.02 / f_m, so that the discrete map p -> metric is
smooth and AD computes its derivative exactly, as in tests/test_sensitivity.py).

- AD (forward mode through the solve) against central differences (relative step 1e-3) of a
  per-mesh and a per-bearing metric, each named by mesh / bearing name, with respect to a
  bearing stiffness (named by bearing) and the overload;
- a one-step design run (reverse mode, L-BFGS) on two bearing stiffnesses that decreases its
  objective.
"""

import dataclasses

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear import sensitivity as sens
from jaxgear.design import BoundedDesign, EnvelopeObjective, optimize

SETTINGS = {"duration": 2 / 575.0, "transient": 0.002, "sample_rate": 25600.0,
            "stepsize_controller": dfx.ConstantStepSize()}
WRT = ("bearing_idler_front.k_radial", "overload")
METRICS = ("mesh_idler_pad_center_distance_offset_mean", "mesh_idler_pad_dte_std",
           "bearing_idler_front_radial_mean", "bearing_pad_rear_radial_mean")


@pytest.fixture(scope="module", autouse=True)
def _promotion():
    # as tests/test_sensitivity.py and tests/test_design.py (solve.py's q_s broadcast; optax's
    # mixed integer counters)
    with jax.numpy_rank_promotion("allow"), jax.numpy_dtype_promotion("standard"):
        yield


@pytest.fixture(scope="module")
def model():
    t = jg.cases.TRAINS["accessory_train"]()
    t = dataclasses.replace(t, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(m.pair, stiffness_model="iso6336"))
        for m in t.meshes))
    return jg.build(t)


@pytest.mark.slow
def test_train_parameter_names_and_mapping(model):
    """Measured 3 s, plus 22 s for the build of the module's model (shared 2-core machine)."""
    man = jg.LevelFlight(5 * jg.G0)
    names = sens.parameter_names(model, man)
    assert len(names) == len(set(names))
    for n in ("bearing6.k_radial", "input.disk_mass", "idler.density_scale", "pad.disk_Ip",
              "mesh_idler_pad.damping_ratio", "mesh_input_idler.te_amplitude", "overload"):
        assert n in names, n
    assert not any(n.startswith(("driving.", "driven.")) for n in names)
    # a bearing by name is the bearing of that number
    p = sens.get_parameters(model, man, ("bearing_idler_front.k_radial", "bearing3.k_radial",
                                         "mesh_idler_pad.damping_ratio", "mesh.damping_ratio"))
    t = model.case
    assert float(p["bearing_idler_front.k_radial"]) == float(p["bearing3.k_radial"]) \
        == t.bearings[2].k_radial
    # ζ of each mesh back from its c_m with the inertias of that mesh's two shafts
    for k in (0, 1):
        assert float(p[("mesh.damping_ratio", "mesh_idler_pad.damping_ratio")[k]]) == \
            pytest.approx(t.meshes[k].pair.damping_ratio, rel=1e-10)
    m2, _ = sens.set_parameters(model, man, {"bearing_pad_rear.k_tilt": 3e4,
                                             "mesh_idler_pad.te_amplitude": 6e-6})
    assert np.asarray(m2.bearings[5].k)[3:5] == pytest.approx([3e4, 3e4])
    a = np.asarray(model.extra_meshes[0].mesh.error.amplitudes)
    np.testing.assert_allclose(np.asarray(m2.extra_meshes[0].mesh.error.amplitudes),
                               a * 6e-6 / a[0], rtol=1e-14)
    np.testing.assert_array_equal(np.asarray(m2.mesh.mesh.error.amplitudes),
                                  np.asarray(model.mesh.mesh.error.amplitudes))
    for bad, match in (("bearing_nowhere.k_radial", "no bearing named 'nowhere'"),
                       ("driving.disk_mass", "no shaft 'driving'"),
                       ("mesh_m9.damping_ratio", "no mesh 'm9'"),
                       ("driving.segment1.length", "no shaft 'driving'")):
        with pytest.raises(ValueError, match=match):
            sens.get_parameters(model, man, (bad,))
    with pytest.raises(ValueError, match="unknown metric 'bearing_nowhere_radial_mean'"):
        jg.sensitivities(model, man, metrics=["bearing_nowhere_radial_mean"], wrt=["overload"])


@pytest.mark.slow
def test_train_gradients_match_central_differences(model):
    """Forward mode, 2 tangents; FD: 4 solves in one vmapped program. Measured 243 s on the
    shared 2-core machine at load average 13 (compilation dominates; not measured quiet)."""
    man = jg.LevelFlight(5 * jg.G0)
    s = jg.sensitivities(model, man, metrics=METRICS, wrt=WRT, **SETTINGS)
    p0 = sens.get_parameters(model, man, WRT)
    f = sens.metric_function(model, man, METRICS, WRT, **SETTINGS)
    base = jnp.stack([p0[n] for n in WRT])
    h = 1e-3 * jnp.abs(base)
    pts = base[None, :] + jnp.concatenate([jnp.diag(h), -jnp.diag(h)], axis=0)
    vals = np.asarray(eqx.filter_jit(jax.vmap(lambda x: f(dict(zip(WRT, x)))))(pts))
    J_fd = ((vals[:2] - vals[2:]) / (2.0 * np.asarray(h)[:, None])).T  # (M, P)
    f0 = np.asarray(s.values)
    assert np.all(np.abs(f0) > 0)
    E_ad = np.asarray(s.elasticities())
    E_fd = np.asarray(base)[None, :] * J_fd / f0[:, None]
    for i, m in enumerate(METRICS):
        for j, p in enumerate(WRT):
            scale = np.max(np.abs(E_fd[:, j]))
            assert scale > 1e-6, f"{p}: no metric depends on it"
            err = abs(E_ad[i, j] - E_fd[i, j]) / scale
            assert err < 1e-3, f"d {m} / d {p}: AD {E_ad[i, j]:.6g}, FD {E_fd[i, j]:.6g}"


@pytest.mark.slow
def test_train_design_decreases_objective(model):
    """One L-BFGS step through the solve (reverse mode, a 0/20 g envelope) lowers the objective."""
    design = BoundedDesign(("bearing_idler_front.k_radial", "bearing_idler_rear.k_radial"),
                           [3e8] * 2, [5e9] * 2)
    obj = EnvelopeObjective(model, design, (0.0, 20.0), metric="mesh_idler_pad_dte_std",
                            temperature=0.02, penalty=0.02, **SETTINGS)
    res = optimize(obj, steps=1)
    h = np.asarray(res.history)
    assert len(h) >= 2, f"no accepted step ({res.stopped}): {res.log}"
    assert np.all(np.diff(h) < 0.0) and h[-1] < h[0]
    # the reported objective is the objective at the returned design
    assert float(obj(res.z)) == pytest.approx(h[-1], rel=1e-10)
