"""jaxgear.io: Dataset layout, units, spectra against closed forms, CSV, all-or-nothing writes."""

import math

import numpy as np
import pytest
import xarray as xr

import jaxgear as jg
from jaxgear import io

import _synthetic as syn


def test_response_dataset_layout_and_values():
    case = jg.cases.centrifuge_rig()
    ds = io.response_to_xarray(syn.response(), case=case)
    assert dict(ds.sizes) == {"time": syn.T, "frequency": syn.T // 2 + 1, "bearing": 4,
                              "component": 4, "axis": 3}
    for name in list(ds.data_vars) + list(ds.coords):
        if name not in ("component", "axis"):
            assert "units" in ds[name].attrs, name
    assert ds.attrs["case_name"] == "centrifuge_rig"
    assert jg.load_case  # provenance: the attribute is the full case file
    assert ds.attrs["case_toml"] == jg.casefile.case_to_toml(case)
    assert ds.attrs["jaxgear_version"] == jg.__version__
    # bearing 2 components and angle against the closed form
    b2 = ds.bearing_load.sel(bearing=2).mean("time")
    np.testing.assert_allclose(b2.values, [syn.FX, syn.FY, syn.FZ, math.hypot(syn.FX, syn.FY)], rtol=1e-12)
    assert float(ds.bearing_load_angle.sel(bearing=2).mean()) == pytest.approx(math.degrees(math.atan2(syn.FY, syn.FX)), rel=1e-12)
    assert float(ds.bearing_moment.sel(bearing=1, axis="x").mean()) == pytest.approx(7.0)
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


def test_response_with_overload_has_sweep_layout():
    ds = io.response_to_xarray(syn.response(), overload_g=5.0)
    assert ds.sizes["overload_g"] == 1 and float(ds.overload_g[0]) == 5.0
    assert ds.mesh_dte.dims == ("overload_g", "time")
    assert ds.overload_g.attrs["units"] == "g"


def test_sweep_dataset_netcdf_round_trip(tmp_path):
    sw = syn.sweep()
    ds = sw.to_xarray()  # Sweep.to_xarray goes through io.sweep_to_xarray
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
    header = p.read_text().splitlines()[0].split(",")
    assert header == ["overload_g", *jg.SUMMARY_NAMES]
    back = io.read_summary_csv(p)
    assert back == rows  # repr-precision floats come back exactly
    with pytest.raises(ValueError, match=r"row 0 has missing columns \['dte_mean'\]"):
        io.write_summary_csv(p, [{k: v for k, v in rows[0].items() if k != "dte_mean"}])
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
