"""Per-mesh outputs of a gear train: `mesh_<name>_...` summary names (the unprefixed mesh names
stay the first mesh's), and each mesh's transmission error at its own mesh frequency."""

import dataclasses

import numpy as np
import pytest
from _train_fixtures import two_stage_train

import jaxgear as jg
from jaxgear import build_train
from jaxgear.metrics import _OTHER_NAMES, MESH_METRIC_NAMES, amplitude_at, summary_names


def test_per_mesh_summary_names():
    assert set(MESH_METRIC_NAMES) <= set(_OTHER_NAMES)
    names = summary_names(6, mesh_names=("stage1", "stage2"))
    assert names[: len(summary_names(6))] == summary_names(6)  # the old names, unchanged
    tail = names[len(summary_names(6)):]
    assert len(tail) == 2 * len(MESH_METRIC_NAMES) and len(set(names)) == len(names)
    for n in ("mesh_stage2_dte_rms", "mesh_stage2_force_normal_mean",
              "mesh_stage1_stiffness_fm_amp", "mesh_stage2_center_distance_offset_mean",
              "mesh_stage1_contact_stress_fm_amp"):
        assert n in tail


@pytest.mark.slow
def test_two_stage_train_per_mesh_outputs_and_mesh_lines():
    """Measured ~60 s (two-stage train, 0.03 s simulated, rigid ground)."""
    gp = jg.cases.agb_linear().gear_pair
    t = two_stage_train()
    te = {"te_amplitudes": gp.te_amplitudes, "te_phases": gp.te_phases}
    t = dataclasses.replace(t, meshes=tuple(
        dataclasses.replace(m, pair=dataclasses.replace(m.pair, **te)) for m in t.meshes))
    model = build_train(t)
    res = jg.simulate(model, jg.LevelFlight(accel=0.0), duration=0.02, transient=0.01)
    out = jg.summarize(res)
    assert tuple(out) == summary_names(6, mesh_names=("stage1", "stage2"))
    for n in MESH_METRIC_NAMES:  # the unprefixed names are the first mesh's
        assert out[f"mesh_stage1_{n.removeprefix('mesh_')}"] == out[n]
    f1, f2 = res.mesh_frequencies
    assert f1 == pytest.approx(23 * model.f_shaft1, rel=1e-14)
    assert f2 == pytest.approx(25 * model.f_shaft1 * 23 / 57, rel=1e-14)
    # each mesh's DTE carries its own mesh line (its TE) above the other mesh's line
    ts = res.ts
    d1, d2 = res.mesh["dte"], res.extra_meshes[0]["dte"]
    a11, a12 = float(amplitude_at(d1, ts, f1)), float(amplitude_at(d1, ts, f2))
    a22, a21 = float(amplitude_at(d2, ts, f2)), float(amplitude_at(d2, ts, f1))
    assert a11 > 3 * a12 and a22 > 3 * a21
    # the mean normal force of stage 2 carries the counter shaft's torque: F = T (z2/z1) / r_b3
    rb3 = 0.5 * gp.module_n * 25 * np.cos(gp.pressure_angle_n)
    T_in = float(model.input_torque)
    assert out["mesh_stage2_force_normal_mean"] == pytest.approx(T_in * 57 / 23 / rb3, rel=2e-3)
    # power balance over the window (whole periods of the first mesh): what the load coupling
    # absorbs on average is the input power (the damping dissipates a negligible part)
    T_c = (float(model.load_stiffness) * res.q[:, model.output_dof]
           + float(model.load_damping) * res.qdot[:, model.output_dof])
    P_out = float(np.mean(T_c)) * float(model.spin[2])
    assert P_out == pytest.approx(T_in * float(model.speed), rel=1e-3)


def test_per_bearing_summary_names_by_bearing_name(tmp_path):
    """A gear train's summary names every bearing by name too (`bearing_<name>_<metric>`, after
    the per-mesh names), equal to its numbered metric; csv round trip, units, descriptions."""
    import dataclasses

    import _synthetic as syn
    import jax.numpy as jnp

    from jaxgear import io
    from jaxgear.metrics import BEARING_METRIC_NAMES, bearing_names_of

    bn = ("in_front", "in_rear", "idler_x", "idler_y")
    names = summary_names(4, mesh_names=("m1",), bearing_names=bn)
    plain = summary_names(4, mesh_names=("m1",))
    assert names[: len(plain)] == plain and len(set(names)) == len(names)
    assert names[len(plain):] == tuple(f"bearing_{b}_{m}" for b in bn for m in BEARING_METRIC_NAMES)
    assert bearing_names_of(names) == bn and bearing_names_of(plain) == ()
    with pytest.raises(ValueError, match="bearing_names has 3 names for n_bearings=4"):
        summary_names(4, bearing_names=bn[:3])
    res = dataclasses.replace(syn.response(), mesh_names=("m1",), mesh_frequencies=(syn.F_MESH,))
    assert tuple(jg.summarize(res)) == plain  # no names known: numbered only
    out = jg.summarize(res, bearing_names=bn)
    assert tuple(out) == names
    for i, b in enumerate(bn, start=1):
        for m in BEARING_METRIC_NAMES:
            assert out[f"bearing_{b}_{m}"] == out[f"bearing{i}_{m}"]
    # bearing 2 of the synthetic response carries (3000, 4000, -120) N: radial 5 kN
    assert float(out["bearing_in_rear_radial_mean"]) == pytest.approx(5000.0, rel=1e-12)
    assert float(out["bearing_in_rear_angle_deg"]) == pytest.approx(
        np.degrees(np.arctan2(4000.0, 3000.0)), rel=1e-12)
    rows = io.summary_rows({k: jnp.asarray(v) for k, v in out.items()}, [0.0])
    io.write_summary_csv(tmp_path / "s.csv", rows)
    back = io.read_summary_csv(tmp_path / "s.csv")[0]
    assert tuple(back)[1:] == names
    assert io.summary_units("bearing_idler_x_angle_deg") == "deg"
    assert io.summary_units("bearing_idler_x_z_mean") == "N"
    assert io.summary_description("bearing_idler_x_z_mean") == (
        "time mean of the axial (z) load of bearing idler_x (shaft on casing)")
    assert io.summary_label("bearing_idler_y_radial_p2p") == (
        "bearing idler_y radial load, peak-to-peak")
