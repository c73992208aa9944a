"""Chunked, resumable studies and their statistics (docs/scale-out.md), on closed-form models.

A `FunctionModel` makes every check exact or statistical with a known answer: the metrics of
`_linear` are a known linear function of the parameters (so the standardised regression
coefficients are known in closed form), `_identity` returns a parameter itself (so the
metric's quantiles are the distribution's), and `_failing` gives NaN in part of the
parameter space (those cases must be recorded as failed, the others not).
"""

import math
import pathlib

import h5netcdf
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.sampling import (
    LogNormal,
    Normal,
    TruncatedNormal,
    Uniform,
    describe,
    sample,
    sensitivity_ranking,
)
from jaxgear.study import FunctionModel, open_study, study

BETA = {"a": 3.0, "b": -1.0, "c": 0.1}
DISTS = {"a": Uniform(0.0, 1.0), "b": Normal(0.0, 2.0), "c": TruncatedNormal(1.0, 0.5, 0.0, 3.0)}


def _linear(v, overload_g):
    y = sum(BETA[k] * v[k] for k in BETA) + 0.0 * overload_g
    return {"y": y, "y2": y * overload_g, "spec": jnp.full(5, 1.0) * v["a"]}


def _identity(v, overload_g):
    return {"x": v["x"] + 0.0 * overload_g}


def _failing(v, overload_g):
    return {"y": jnp.where(v["a"] > 0.8, jnp.nan, v["a"] + overload_g)}


LINEAR = FunctionModel(_linear, parameters=("a", "b", "c"), metrics=("y", "y2"),
                       spectra=("spec",), frequencies=(0.0, 1.0, 2.0, 3.0, 4.0), name="linear",
                       ranges=(("c", (0.0, math.inf, False)),))


def _read(path):
    """Every variable and attribute of a store (NumPy), for file equality."""
    with h5netcdf.File(path, "r") as f:
        return ({k: np.asarray(v[...]) for k, v in f.variables.items()}, dict(f.attrs))


def _assert_same_file(p, q):
    (va, aa), (vb, ab) = _read(p), _read(q)
    assert aa == ab
    assert set(va) == set(vb)
    for k in va:
        np.testing.assert_array_equal(va[k], vb[k], err_msg=k)


def test_study_srcs_and_ranking_match_the_linear_model(tmp_path):
    res = study(LINEAR, DISTS, n=400, store=tmp_path / "s.nc", overloads_g=[1.0, 2.0],
                chunk_size=128, spectra=["spec"], seed=3)
    assert res.complete and res.status.shape == (400, 2) and np.all(res.status == 1)
    # exact metrics: y = sum beta_k p_k at every case
    y = sum(BETA[k] * res.parameters[k] for k in BETA)
    np.testing.assert_allclose(res.metrics["y"][:, 0], y, rtol=1e-12)
    np.testing.assert_allclose(res.metrics["y2"][:, 1], 2 * y, rtol=1e-12)
    # SRC_k = beta_k sigma_k / sigma_y (independent inputs) from the distributions' own std
    sig = {k: d.frozen().std() for k, d in DISTS.items()}
    sy = math.sqrt(sum((BETA[k] * sig[k]) ** 2 for k in BETA))
    rk = res.ranking("y")
    assert [r["parameter"] for r in rk] == ["b", "a", "c"]  # |SRC| 0.94 > 0.34 > 0.01
    for r in rk:
        assert r["src"] == pytest.approx(BETA[r["parameter"]] * sig[r["parameter"]] / sy,
                                         abs=0.03)
        assert r["r2"] == pytest.approx(1.0, abs=1e-9)
    w = res.worst("y", count=2)
    assert w[0]["value"] == pytest.approx(float(np.max(res.metrics["y"])))
    assert w[0]["b"] == pytest.approx(float(res.parameters["b"][w[0]["case"]]))
    with h5netcdf.File(tmp_path / "s.nc", "r") as f:
        spec = np.asarray(f.variables["spec_spectrum"][...])
    np.testing.assert_allclose(spec[:, 0, 3], res.parameters["a"], rtol=1e-12)


def test_ranking_is_independent_of_the_parameters_units():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=300), rng.normal(size=300)
    y = 2.0 * a + 1.0 * b
    one = sensitivity_ranking({"a": a, "b": b}, y)
    # the same model with a in micrometres-as-metres and b in N/m-like magnitudes
    two = sensitivity_ranking({"a": 1e-6 * a, "b": 1e9 * b}, y)
    for r1, r2 in zip(one, two):
        assert r1["parameter"] == r2["parameter"]
        assert r2["src"] == pytest.approx(r1["src"], rel=1e-9)
        assert r2["spearman"] == pytest.approx(r1["spearman"], rel=1e-12)
    assert two[0]["r2"] == pytest.approx(1.0, abs=1e-12)
    assert two[0]["src"] == pytest.approx(2.0 / math.sqrt(5.0), abs=0.05)


@pytest.mark.parametrize("method", ["lhs", "random"])
def test_sampled_quantiles_match_the_distribution(tmp_path, method):
    dist = TruncatedNormal(2.0, 1.0, 1.0, 5.0)
    model = FunctionModel(_identity, parameters=("x",), metrics=("x",))
    n = 500
    res = study(model, {"x": dist}, n=n, store=tmp_path / "q.nc", chunk_size=250, method=method,
                seed=11)
    qs = (0.05, 0.25, 0.5, 0.75, 0.95)
    s = res.statistics("x", quantiles=qs)[0]
    for q in qs:
        # the CDF at the empirical quantile: ~1/n for LHS (one sample per stratum), the
        # binomial spread sqrt(q(1-q)/n) (4 sigma) for plain Monte Carlo
        tol = 2.0 / n if method == "lhs" else 4 * math.sqrt(q * (1 - q) / n)
        assert abs(dist.frozen().cdf(s[f"q{100 * q:g}"]) - q) < tol, q
    assert s["mean"] == pytest.approx(dist.frozen().mean(), abs=4 * dist.frozen().std() / math.sqrt(n))
    assert 1.0 <= s["min"] and s["max"] <= 5.0


def test_failed_cases_are_recorded_and_do_not_stop_the_others(tmp_path):
    model = FunctionModel(_failing, parameters=("a",), metrics=("y",))
    res = study(model, {"a": Uniform(0.0, 1.0)}, n=50, store=tmp_path / "f.nc", chunk_size=16,
                overloads_g=[0.0, 1.0])
    a = res.parameters["a"]
    np.testing.assert_array_equal(res.failed, np.flatnonzero(a > 0.8))
    assert 0 < res.failed.size < 50
    ok = a <= 0.8
    np.testing.assert_allclose(res.metrics["y"][ok, 1], a[ok] + 1.0)
    assert np.all(np.isnan(res.metrics["y"][~ok]))
    assert res.statistics("y")[0]["n"] == int(ok.sum())


def test_interrupted_study_resumes_to_the_same_file(tmp_path):
    kw = {"n": 40, "chunk_size": 10, "overloads_g": [0.5, 1.5], "spectra": ["spec"], "seed": 5}
    study(LINEAR, DISTS, store=tmp_path / "full.nc", **kw)
    seen = []

    def stop_after_first(info):
        seen.append(info["chunk"])
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study(LINEAR, DISTS, store=tmp_path / "part.nc", progress=stop_after_first, **kw)
    part = open_study(tmp_path / "part.nc")
    assert not part.complete and seen == [1]
    assert np.all(part.status[:10] == 1) and np.all(part.status[10:] == 0)
    again = []
    res = study(LINEAR, DISTS, store=tmp_path / "part.nc", progress=lambda i: again.append(i["chunk"]),
                **kw)
    assert again == [2, 3, 4]  # the finished chunk is not recomputed
    assert res.complete
    _assert_same_file(tmp_path / "full.nc", tmp_path / "part.nc")


def test_a_store_of_another_study_is_refused_untouched(tmp_path):
    p = tmp_path / "s.nc"
    study(LINEAR, DISTS, n=8, store=p, chunk_size=8)
    before = p.read_bytes()
    with pytest.raises(ValueError, match=r"belongs to a different study"):
        study(LINEAR, DISTS, n=8, store=p, chunk_size=8, seed=1)
    (tmp_path / "junk.nc").write_text("not netcdf")
    with pytest.raises(ValueError, match=r"is not a netCDF study store"):
        study(LINEAR, DISTS, n=8, store=tmp_path / "junk.nc")
    assert p.read_bytes() == before


@pytest.mark.parametrize("params, match", [
    ({"d": Uniform(0, 1)}, r"unknown parameter 'd'"),
    ({"c": Normal(1.0, 0.5)}, r"parameters\['c'\]: the Normal support \[-inf, inf\] of 'c' leaves its valid range \[0, inf\]"),
    ({"c": Uniform(-1.0, 1.0)}, r"parameters\['c'\].*leaves its valid range"),
])
def test_bad_specs_raise_before_writing(tmp_path, params, match):
    with pytest.raises(ValueError, match=match):
        study(LINEAR, params, n=4, store=tmp_path / "x.nc")
    assert not (tmp_path / "x.nc").exists()


def test_distribution_errors_name_the_field():
    with pytest.raises(ValueError, match=r"Uniform: low=2.0 >= high=1.0: the range is empty or inverted"):
        Uniform(2.0, 1.0)
    with pytest.raises(ValueError, match=r"Uniform: low=1.0 >= high=1.0"):
        Uniform(1.0, 1.0)
    with pytest.raises(ValueError, match=r"Normal.std = 0.0: must be > 0"):
        Normal(1.0, 0.0)
    with pytest.raises(ValueError, match=r"TruncatedNormal: low=3.0 >= high=0.0"):
        TruncatedNormal(1.0, 1.0, 3.0, 0.0)
    with pytest.raises(ValueError, match=r"method='sobol'"):
        sample({"a": Uniform(0, 1)}, 4, method="sobol")
    with pytest.raises(ValueError, match=r"metrics \['nope'\] unknown"):
        study(LINEAR, DISTS, n=4, store="unused.nc", metrics=["nope"])
    assert not pathlib.Path("unused.nc").exists()


def test_lhs_puts_one_sample_in_each_stratum():
    n = 64
    s = sample({"a": Uniform(0.0, 1.0), "b": LogNormal(2.0, 0.3)}, n, seed=2)
    for k, d in (("a", Uniform(0.0, 1.0)), ("b", LogNormal(2.0, 0.3))):
        strata = np.floor(d.frozen().cdf(s[k]) * n).astype(int)
        np.testing.assert_array_equal(np.sort(strata), np.arange(n))
    np.testing.assert_array_equal(sample({"a": Uniform(0, 1)}, 5, seed=9)["a"],
                                  sample({"a": Uniform(0, 1)}, 5, seed=9)["a"])
    d = describe(np.array([1.0, np.nan, 3.0]))
    assert d["n"] == 2 and d["mean"] == 2.0 and d["q50"] == 2.0
