"""Regression: the summaries recorded before the model was made of composable parts
(tests/data/, written by the code at 8e3cf2a) are reproduced.

**Inputs.** The cases are read from the saved TOML files, so a later change of the built-in
case defaults does not move the reference. They are the linear-bearing cases (`agb_linear`,
`centrifuge_rig_linear`; the built-in `agb` and `centrifuge_rig` now carry rolling-element
bearings), checked below. Where a default changed after the recording, the
saved file states the old value explicitly: the tooth-stiffness bore, for which the old model
used half the root radius as the gear-body inner radius, so `bore_diameter{1,2}_mm` is the
root radius r_f of that code to the last bit (AGB 45.286623317542817 / 120.08532735217131 mm,
rig 14.5 / 39.5 mm). An earlier version of these files pinned a bore 5e-8 off r_f, which moved
the mesh stiffness by 8e-9 and hid the exactness below.

**Constant step: the equations are the same to round-off.** The two full-length sweeps (the
11-case AGB overload sweep with the full casing and the case's duration, the rig's four arm
speeds) were also recorded with the 8e3cf2a code at a CONSTANT step (`diffrax.ConstantStepSize`,
the same Tsit5 solver, 1/N of the mesh period well inside the stability region;
tests/data/record_constant_step_references.py records them and says how the step is chosen).
With no step-size decisions every summary agrees to <= 7.6e-11 relative (AGB; rig 1.8e-11;
means <= 5e-13; measured 2026-12-16): asserted at 1e-9. The short coarse AGB simulate agrees
to 7.1e-11 with the adaptive controller too (its step sequence is unchanged): 1e-9.

**Adaptive steps: the accuracy of the time stepping.** In the longer adaptive runs a last-bit
difference in the compiled arithmetic (XLA fuses the restructured program differently) moves a
step-size decision, after which the step sequence and the results differ by the solver's own
error: the coarse 3-case sweep by <= 4.1e-8 (asserted 1e-7), the full AGB sweep's means by
~3e-9 and its peak-to-peak and RMS fluctuations by ~2e-5 (asserted 1e-8 and 1e-4), the rig
(rtol 1e-5, its casing acceleration accurate to ~1 % at that tolerance, benchmarks/README.md)
by ~2e-4 (asserted 1e-3). Slow where the model is full size.
"""

import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg

DATA = pathlib.Path(__file__).parent / "data"


def _mismatches(ref: dict, summary: dict, rtol: float = 1e-9, names=None) -> list[str]:
    """Every recorded summary against the new one. The references were recorded under the
    old names: a fluctuation recorded as `*_rms` (about the mean) is now `*_std`
    (`jg.metrics.RENAMED`), so it is compared under its new name."""
    bad = []
    for name in ref["summary"] if names is None else names:
        want = np.asarray(ref["summary"][name], dtype=np.float64)
        got = np.asarray(summary[jg.metrics.RENAMED.get(name, name)], dtype=np.float64)
        scale = max(float(np.max(np.abs(want))), 1e-300)
        err = float(np.max(np.abs(got - want))) / scale
        if not err <= rtol:
            bad.append(f"{name}: relative error {err:.2e}")
    return bad


def test_reference_cases_are_the_linear_bearing_cases():
    # the recorded cases carry the linear bearings of agb_linear / centrifuge_rig_linear, and
    # their layout (the files write their own decimals: a node at 103 mm is 0.103 there, the
    # factory's 103 * 1e-3 one bit off, so positions are compared to round-off)
    for file, name in (("agb_coarse_reference_case.toml", "agb_linear"),
                       ("agb_reference_case.toml", "agb_linear"),
                       ("rig_reference_case.toml", "centrifuge_rig_linear")):
        ref, case = jg.load_case(DATA / file), jg.cases.get(name)
        assert ref.bearings == case.bearings, file
        assert all(type(b) is jg.Bearing for b in ref.bearings), file
        for which in ("driving_shaft", "driven_shaft"):
            r, c = getattr(ref, which), getattr(case, which)
            assert [n.name for n in r.nodes] == [n.name for n in c.nodes], file
            np.testing.assert_allclose([n.z for n in r.nodes], [n.z for n in c.nodes], rtol=1e-15)
            assert r.segments == c.segments and r.disks == c.disks, file


def test_coarse_agb_simulate_matches_the_reference():
    ref = json.loads((DATA / "agb_coarse_simulate_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_coarse_reference_case.toml"))
    res = jg.simulate(model, jg.LevelFlight(ref["accel_g"][0] * jg.G0),
                      duration=ref["duration"], transient=ref["transient"])
    s = jg.summarize(res)
    # measured 7.1e-11 (the same step sequence as the recording)
    assert _mismatches(ref, {k: np.asarray(s[k])[None] for k in jg.SUMMARY_NAMES}, rtol=1e-9) == []


@pytest.mark.slow
def test_coarse_agb_sweep_matches_the_reference():
    ref = json.loads((DATA / "agb_coarse_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_coarse_reference_case.toml"))
    sw = jg.sweep(model, accel_g=jnp.asarray(ref["accel_g"]), keep_responses=False,
                  duration=ref["duration"], transient=ref["transient"])
    # as the single simulate above (step sequence)
    assert _mismatches(ref, sw.summary, rtol=1e-7) == []


@pytest.mark.slow
def test_agb_overload_sweep_matches_the_reference():
    ref = json.loads((DATA / "agb_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_reference_case.toml"))
    sw = jg.sweep(model, accel_g=jnp.asarray(ref["accel_g"]), keep_responses=False)
    means = [k for k in ref["summary"] if k.endswith("_mean")]
    assert _mismatches(ref, sw.summary, rtol=1e-8, names=means) == []
    assert _mismatches(ref, sw.summary, rtol=1e-4) == []


@pytest.mark.slow
def test_rig_arm_speed_sweep_matches_the_reference():
    """The centrifuge rig at 0 / 33.8 / 47.9 / 58.6 r/min (experiments/centrifuge_validation.py)."""
    import equinox as eqx

    ref = json.loads((DATA / "rig_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "rig_reference_case.toml"))
    speeds = jnp.asarray(ref["speeds_rpm"])
    man = eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed_rpm=s))(speeds)
    sw = jg.sweep(model, maneuvers=man, keep_responses=False)
    assert _mismatches(ref, sw.summary, rtol=1e-3) == []


def _constant_step(name):
    import diffrax as dfx

    ref = json.loads((DATA / f"{name}_sweep_constant_step_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / ref["case"]))
    assert model.n_modes == ref["n_modes"]  # the same Ritz basis size as the recording
    kw = {"stepsize_controller": dfx.ConstantStepSize(), "dt0": ref["dt0"], "max_steps": 10**6,
          "keep_responses": False}
    return ref, model, kw


@pytest.mark.slow
def test_agb_overload_sweep_constant_step():
    ref, model, kw = _constant_step("agb")
    sw = jg.sweep(model, accel_g=jnp.asarray(ref["accel_g"]), **kw)
    assert _mismatches(ref, sw.summary, rtol=1e-9) == []  # measured <= 7.6e-11


@pytest.mark.slow
def test_rig_arm_speed_sweep_constant_step():
    import equinox as eqx

    ref, model, kw = _constant_step("rig")
    man = eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed_rpm=s))(jnp.asarray(ref["speeds_rpm"]))
    sw = jg.sweep(model, maneuvers=man, **kw)
    assert _mismatches(ref, sw.summary, rtol=1e-9) == []  # measured <= 1.8e-11
