"""jaxgear.io: Dataset layout, units, spectra against closed forms, CSV, all-or-nothing writes."""

import math

import _synthetic as syn
import equinox as eqx
import numpy as np
import pytest
import xarray as xr

import jaxgear as jg
from jaxgear import io


def test_response_dataset_layout_and_values():
    case = jg.cases.centrifuge_rig()
    ds = io.response_to_xarray(syn.response(), case=case)
    assert dict(ds.sizes) == {"time": syn.T, "frequency": syn.T // 2 + 1, "bearing": 4,
                              "component": 4, "axis": 3}
    for name in list(ds.data_vars) + list(ds.coords):
        if name not in ("component", "axis", "bearing"):
            assert "units" in ds[name].attrs, name
    # bearings labelled with the case's names, numbers of the summary keys beside them
    assert list(ds.bearing.values) == [b.name for b in case.bearings]
    assert list(ds.bearing_number.values) == [1, 2, 3, 4]
    assert ds.attrs["bearing_names"].startswith(f"bearing1 = {case.bearings[0].name}; ")
    # the definitions are explicit: the backlash offset inside the DTE, what the deflection is
    assert "δ = e + b + Δ_m" in ds.mesh_dte.attrs["long_name"]
    assert "elastic tooth-pair deflection" in ds.mesh_deflection.attrs["long_name"]
    assert "docs/conventions.md" in ds.attrs["conventions"]
    texts = [str(v) for k, v in ds.attrs.items() if k != "case_toml"] + [
        str(ds[v].attrs) for v in list(ds.data_vars) + list(ds.coords)]
    assert not any("docs/index.md" in t or "docs/api/index.md" in t for t in texts)
    assert ds.attrs["case_name"] == "centrifuge_rig"
    assert jg.load_case  # provenance: the attribute is the full case file
    assert ds.attrs["case_toml"] == jg.casefile.case_to_toml(case)
    assert ds.attrs["jaxgear_version"] == jg.__version__
    # bearing 2 components and angle against the closed form
    b2 = ds.bearing_load.isel(bearing=1).mean("time")
    np.testing.assert_allclose(b2.values, [syn.FX, syn.FY, syn.FZ, math.hypot(syn.FX, syn.FY)], rtol=1e-12)
    assert float(ds.bearing_load_angle.isel(bearing=1).mean()) == pytest.approx(math.degrees(math.atan2(syn.FY, syn.FX)), rel=1e-12)
    assert float(ds.bearing_moment.isel(bearing=0).sel(axis="x").mean()) == pytest.approx(7.0)
    # spectra: a sinusoid of amplitude A is a line of height A at its frequency (whole periods)
    s = ds.mesh_dte_spectrum
    assert float(s.sel(frequency=syn.F_MESH)) == pytest.approx(syn.A_DTE, rel=1e-9)
    assert float(s.drop_sel(frequency=[0.0, syn.F_MESH]).max()) < 1e-9 * syn.A_DTE
    a = ds.casing_acceleration_spectrum.sel(axis="x")
    assert float(a.sel(frequency=2 * syn.F_MESH)) == pytest.approx(syn.A_ACC, rel=1e-9)
    assert ds.mesh_dte_spectrum.attrs["units"] == "m"
    # summaries included, with SI units
    assert float(ds.bearing2_radial_mean) == pytest.approx(5000.0, rel=1e-12)
    assert ds.bearing2_radial_mean.attrs["units"] == "N"
    assert ds.mesh_stiffness_mean.attrs["units"] == "N/m"
    assert int(ds.solver_result) == 0


def test_solver_result_names_jaxgear_codes():
    # a jaxgear code (beyond diffrax's) is stored with its own message, not as "unknown"
    res = eqx.tree_at(lambda r: r.result, syn.response(), jg.RESULTS.nonfinite_state)
    da = io.response_to_xarray(res).solver_result
    code = int(da)
    assert code != 0 and da.attrs["messages"].startswith(f"{code}: non-finite state (NaN or inf)")
    assert io.response_to_xarray(syn.response()).solver_result.attrs["messages"] == "0: successful"


def test_response_with_overload_has_sweep_layout():
    ds = io.response_to_xarray(syn.response(), overload_g=5.0)
    assert ds.sizes["overload_g"] == 1 and float(ds.overload_g[0]) == 5.0
    assert ds.mesh_dte.dims == ("overload_g", "time")
    assert ds.overload_g.attrs["units"] == "g"


def test_sweep_dataset_netcdf_round_trip(tmp_path):
    sw = syn.sweep()
    ds = sw.to_xarray()  # Sweep.to_xarray goes through io.sweep_to_xarray
    assert "case_toml" not in ds.attrs and str(ds.bearing.values[0]) == "bearing1"
    rig = jg.cases.centrifuge_rig()
    ds_case = sw.to_xarray(case=rig)  # carries the case text, as results.nc from the CLI
    assert ds_case.attrs["case_toml"] == jg.casefile.case_to_toml(rig)
    assert ds.bearing_load.dims == ("overload_g", "time", "bearing", "component")
    np.testing.assert_array_equal(ds.overload_g.values, [-10.0, 0.0, 10.0])
    np.testing.assert_allclose(ds.input_disp_x_mean.values, [0.0, 1e-6, 2e-6], atol=1e-18)
    p = tmp_path / "r.nc"
    ds.to_netcdf(p, engine="h5netcdf")
    with xr.open_dataset(p) as back:  # plain xarray, default engine
        xr.testing.assert_identical(back.load(), ds)


def test_summary_csv_columns_and_round_trip(tmp_path):
    sw = syn.sweep()
    rows = io.summary_rows(sw.summary, sw.overload_g)
    p = tmp_path / "summary.csv"
    io.write_summary_csv(p, rows)
    header, units = (ln.split(",") for ln in p.read_text().splitlines()[:2])
    assert header == ["overload_g", *jg.SUMMARY_NAMES]
    assert units == ["g", *(io.summary_units(n) for n in jg.SUMMARY_NAMES)]
    assert io.summary_csv_units(p)["dte_std"] == "m"
    back = io.read_summary_csv(p)
    assert back == rows  # repr-precision floats come back exactly
    with pytest.raises(ValueError, match=r"row 0 has missing columns \['dte_mean'\]"):
        io.write_summary_csv(p, [{k: v for k, v in rows[0].items() if k != "dte_mean"}])
    nan = dict(rows[1], dte_mean=float("nan"))
    with pytest.raises(ValueError, match=r"row 0 \(overload 0 g\) has non-finite values in \['dte_mean'\]"):
        io.write_summary_csv(tmp_path / "nan.csv", [nan])
    assert not (tmp_path / "nan.csv").exists()
    with pytest.raises(ValueError, match="summary lacks the metrics"):
        io.summary_rows({"dte_mean": 1.0}, [0.0])


def test_write_results_all_or_nothing(tmp_path):
    sw = syn.sweep()
    rows = io.summary_rows(sw.summary, sw.overload_g)
    out = tmp_path / "out"
    paths = io.write_results(out, rows=rows, dataset=sw.to_xarray())
    assert sorted(p.name for p in paths) == ["results.nc", "summary.csv"]
    before = (out / "summary.csv").read_text()

    class Broken:
        def savefig(self, *a, **k):
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        io.write_results(out, rows=rows[:1], dataset=None, figures={"fig": Broken()})
    assert (out / "summary.csv").read_text() == before  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no partial folder left
    with pytest.raises(ValueError, match="exists and is not a folder"):
        io.write_results(out / "summary.csv", rows=rows)


def test_summary_units_unknown_name():
    assert {io.summary_units(n) for n in jg.SUMMARY_NAMES} == {"N", "deg", "m", "N/m", "Pa", "m/s^2"}
    with pytest.raises(ValueError, match="unknown summary metric name 'speed'"):
        io.summary_units("speed")


def test_summary_conventions_rms_mean_std():
    """rms² = mean² + std² for every quantity that has all three; std is about the mean."""
    res = syn.response()
    out = {k: float(v) for k, v in jg.summarize(res).items()}
    assert tuple(out) == jg.SUMMARY_NAMES
    bases = [n[:-5] for n in jg.SUMMARY_NAMES if n.endswith("_mean") and n[:-5] + "_std" in out]
    assert set(bases) >= {"center_distance_offset", "dte", "contact_stress", "casing_accel_x",
                          *(f"mesh_force_{c}" for c in ("normal", "tangential", "radial", "axial"))}
    for b in bases:
        assert b + "_rms" in out, b
        assert out[b + "_rms"] ** 2 == pytest.approx(out[b + "_mean"] ** 2 + out[b + "_std"] ** 2,
                                                     rel=1e-12, abs=1e-290), b
    # against closed forms: the DTE is 10 µm + 2.5 µm sin over whole periods
    assert out["dte_mean"] == pytest.approx(10e-6, rel=1e-12)
    assert out["dte_std"] == pytest.approx(syn.A_DTE / math.sqrt(2), rel=1e-12)
    assert out["dte_rms"] == pytest.approx(math.sqrt(10e-6**2 + syn.A_DTE**2 / 2), rel=1e-12)
    assert out["mesh_force_normal_mean"] == pytest.approx(12e3, rel=1e-12)
    assert out["casing_accel_x_std"] == pytest.approx(syn.A_ACC / math.sqrt(2), rel=1e-12)
    # every quantity with a mean, an RMS or a std has all three (one scheme for all)
    for n in jg.SUMMARY_NAMES:
        for stat in ("_rms", "_std"):
            if n.endswith(stat):
                assert n[: -len(stat)] + "_mean" in out, n
    # the renamed metrics: the old "RMS about the mean" is now *_std, *_rms is plain
    assert set(jg.metrics.RENAMED.values()) <= set(jg.SUMMARY_NAMES)


def test_summary_descriptions_name_bearings_and_units():
    names = [b.name for b in jg.cases.agb().bearings]
    for n in jg.SUMMARY_NAMES:
        assert io.summary_description(n, names) and io.summary_label(n)
    assert io.summary_description("bearing3_radial_mean", ["A", "B", "C", "D"]) == (
        "time mean of the radial load (resultant of x and y) of bearing 3 (C) (shaft on casing)")
    assert "standard deviation about the mean" in io.summary_description("dte_std")
    assert "backlash half gap b" in io.summary_description("dte_mean")
    assert io.summary_units("mesh_force_normal_mean") == "N"
    assert io.summary_units("casing_accel_x_mean") == "m/s^2"


def test_outputs_page_defines_every_output():
    import pathlib
    import re

    page = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text()
    for n in jg.SUMMARY_NAMES:  # every summary name with its unit in the table
        assert re.search(rf"\| `{n}` \| {re.escape(io.summary_units(n))} \| ", page), n
    ds = io.response_to_xarray(syn.response(), case=jg.cases.centrifuge_rig(), overload_g=0.0)
    for v in list(ds.data_vars) + list(ds.coords) + list(ds.attrs):
        if v.endswith("_spectrum") or v in jg.SUMMARY_NAMES:
            continue
        stem = v.replace("mesh_force_", "") if v.startswith("mesh_force_") else v
        assert f"`{v}`" in page or f"_{stem}`" in page, v
    assert not re.search(r"MODEL\.md|DESIGN\.md|\.\./shared|[Ii]ssue", page)
