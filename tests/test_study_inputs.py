"""Bad study input: one line naming the field, nothing written (docs/scale-out.md).

Complements tests/test_study.py (unknown parameter, a Normal / a Uniform leaving the range,
another study's store) and tests/test_study_cli.py (TOML keys): every distribution's empty
or inverted range, each kind of support leaving a valid range (closed and open lower ends,
upper ends), too many devices and a bad group size; and the valid ranges of the gearbox
parameter names. On the closed-form `FunctionModel` (no solve is compiled).
"""

import math

import jax.numpy as jnp
import pytest

from jaxgear.sampling import LogNormal, Normal, Triangular, TruncatedNormal, Uniform
from jaxgear.study import FunctionModel, parameter_range, study


def _fn(v, overload_g):
    return {"y": v["k"] + v["b"] + v["p"] + 0.0 * overload_g}


# k: open lower end (a stiffness, > 0); b: closed lower end (a gap, >= 0); p: at most 1
MODEL = FunctionModel(_fn, parameters=("k", "b", "p"), metrics=("y",),
                      ranges=(("k", (0.0, math.inf, True)), ("b", (0.0, math.inf, False)),
                              ("p", (-math.inf, 1.0, False))))
OK = {"k": Uniform(1.0, 2.0), "b": Uniform(0.0, 1.0), "p": Uniform(-1.0, 1.0)}


@pytest.mark.parametrize("make, match", [
    (lambda: Triangular(2.0, 2.5, 1.0), r"Triangular: low=2.0 >= high=1.0: the range is empty or inverted"),
    (lambda: Triangular(0.0, 2.0, 1.0), r"Triangular: mode=2.0 must lie in \[low, high\]"),
    (lambda: TruncatedNormal(1.0, 1.0, 2.0, 2.0), r"TruncatedNormal: low=2.0 >= high=2.0"),
    (lambda: LogNormal(1.0, 0.0), r"LogNormal\.\w+ = 0.0: must be > 0"),
    (lambda: LogNormal(-1.0, 0.5), r"LogNormal\.\w+ = -1.0: must be > 0"),
    (lambda: Uniform(0.0, math.inf), r"Uniform.high = inf: must be a finite number"),
    (lambda: Normal(float("nan"), 1.0), r"Normal.mean = nan: must be a finite number"),
])
def test_empty_inverted_or_invalid_distributions_name_the_field(make, match):
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name, dist, match", [
    # the open lower end of a stiffness: a support that reaches 0 leaves it
    ("k", Uniform(0.0, 1.0), r"the Uniform support \[0, 1\] of 'k' leaves its valid range \(0, inf\]"),
    ("k", Triangular(0.0, 0.5, 1.0), r"the Triangular support \[0, 1\] of 'k' leaves"),
    ("k", TruncatedNormal(1.0, 1.0, -0.5, 2.0), r"the TruncatedNormal support \[-0.5, 2\] of 'k'"),
    ("k", Normal(1.0, 0.1), r"the Normal support \[-inf, inf\] of 'k'"),
    # a closed lower end: 0 is valid, below is not
    ("b", Uniform(-1e-6, 1.0), r"the Uniform support \[-1e-06, 1\] of 'b' leaves its valid range \[0, inf\]"),
    ("b", LogNormal(1.0, 0.5), None),  # support (0, inf): inside
    ("b", Uniform(0.0, 1.0), None),
    # an upper end
    ("p", Uniform(0.0, 1.5), r"the Uniform support \[0, 1.5\] of 'p' leaves its valid range \[-inf, 1\]"),
    ("p", LogNormal(0.5, 0.1), r"the LogNormal support \[0, inf\] of 'p' leaves"),
])
def test_supports_leaving_the_valid_range_are_refused_before_writing(tmp_path, name, dist, match):
    store = tmp_path / "s.nc"
    params = dict(OK, **{name: dist})
    if match is None:
        res = study(MODEL, params, n=4, store=store, chunk_size=4)
        assert res.complete
        return
    with pytest.raises(ValueError, match=rf"study: parameters\['{name}'\]: " + match) as e:
        study(MODEL, params, n=4, store=store)
    assert "\n" not in str(e.value)
    assert not store.exists()


@pytest.mark.parametrize("kw, match", [
    ({"devices": 5}, r"study: devices=5: only 1 device\(s\) exist \(cpu\); on a CPU, force more"),
    ({"devices": 0}, r"study: devices=0: only 1 device\(s\) exist"),
    ({"devices": ["cpu"]}, r"study: devices=\['cpu'\]: expected an int"),
    ({"group_size": 0}, r"study: group_size=0 must be an integer >= 1"),
    ({"n": 0}, r"study: n=0 must be an integer >= 1"),
    ({"chunk_size": 0}, r"study: chunk_size=0 must be an integer >= 1"),
    ({"overloads_g": []}, r"study: overloads_g=\[\] must be a non-empty list"),
    ({"overloads_g": [0.0, math.nan]}, r"study: overloads_g=.* must be a non-empty list of finite"),
    ({"spectra": ["dte"]}, r"study: spectra \['dte'\] unknown"),
])
def test_bad_study_arguments_are_refused_before_writing(tmp_path, kw, match):
    store = tmp_path / "s.nc"
    with pytest.raises(ValueError, match=match) as e:
        study(MODEL, OK, **{"n": 4, "store": store, **kw})
    assert "\n" not in str(e.value)
    assert not store.exists()


def test_gearbox_parameter_ranges():
    # stiffnesses, masses, the density scale: > 0
    for name in ("bearing1.k_radial", "bearing3.k_axial", "mesh.load_stiffness",
                 "casing.density_scale", "driving.disk_mass", "driving.disk_mass[1]"):
        assert parameter_range(name) == (0.0, math.inf, True), name
    # dampings, backlash, TE amplitudes, tilt/torsion stiffnesses, inertias: >= 0
    for name in ("mesh.damping_ratio", "mesh.te_amplitude1", "mesh.mesh.backlash.b0",
                 "mesh.mesh.error.amplitudes[2]", "bearing2.k_tilt", "bearing1.c_radial",
                 "driving.disk_Ip", "driving.disk_Id[0]"):
        assert parameter_range(name) == (0.0, math.inf, False), name
    # phases and the rest: unbounded
    for name in ("mesh.mesh.error.phases[1]", "mesh.mesh.error.runout1_phase"):
        assert parameter_range(name) == (-math.inf, math.inf, False), name


def test_non_finite_metric_is_a_failed_case_not_a_stop(tmp_path):
    # every case of the middle chunk fails; the chunks before and after are complete
    def fn(v, overload_g):
        return {"y": jnp.where((v["k"] > 1.4) & (v["k"] < 1.6), jnp.inf, v["k"] * overload_g)}

    m = FunctionModel(fn, parameters=("k",), metrics=("y",))
    res = study(m, {"k": Uniform(1.0, 2.0)}, n=30, store=tmp_path / "f.nc", chunk_size=7,
                overloads_g=[1.0, -2.0], method="random", seed=4)
    k = res.parameters["k"]
    bad = (k > 1.4) & (k < 1.6)
    assert 0 < bad.sum() < 30 and res.complete
    assert (res.status[bad] == 2).all() and (res.status[~bad] == 1).all()
    assert jnp.allclose(res.metrics["y"][~bad, 1], -2.0 * k[~bad])
    # the failed cases keep their parameters (the sampled values), their metrics are NaN
    assert (abs(k[bad] - 1.5) < 0.1).all() and jnp.isnan(res.metrics["y"][bad]).all()
    assert [w["case"] for w in res.worst("y", count=30, maneuver=0)] == sorted(
        (i for i in range(30) if not bad[i]), key=lambda i: -k[i])


def test_unknown_solver_setting_is_refused_before_writing(tmp_path, agb_coarse):
    store = tmp_path / "s.nc"
    with pytest.raises(ValueError, match=r"study: unknown solver setting\(s\) \['durations'\]; "
                                         r"expected some of \['duration', 'transient'") as e:
        study(agb_coarse[1], {"bearing1.k_radial": Uniform(4e8, 6e8)}, n=2, store=store,
              durations=0.01)
    assert "\n" not in str(e.value)
    assert not store.exists()
