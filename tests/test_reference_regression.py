"""Regression: the summaries recorded before the model was made of composable parts
(tests/data/, written by the code at 8e3cf2a) are reproduced.

The short coarse-casing AGB runs (one simulate, a 3-case sweep) reproduced them to 1e-9
relative when the refactor was made (the static equilibrium and the reduced operators bit for
bit as before); since the case-file reader reads decimals exactly, a few inputs of the saved
cases load one ulp away from the values they were recorded with, the adaptive controller takes
a slightly different step sequence, and the fluctuation summaries move by its error (measured
<= 3.1e-8): they assert 1e-7. The full-length runs (the 11-case AGB sweep over 0.07 s, the rig's arm
speeds over 0.12 s at rtol 1e-5) reproduce them to the accuracy of the adaptive time
stepping only: a last-bit difference in the compiled arithmetic (XLA fuses the restructured
program differently) moves a step-size decision, after which the step sequence and the
results differ by the solver's own error (AGB: the mean loads to ~2e-9, the peak-to-peak and
RMS fluctuations to ~5e-5; rig: ~2e-4, its casing acceleration being accurate to ~1 % at its
tolerance, benchmarks/README.md). Those two tests assert that level.

The cases are read from the saved TOML files, so a later change of the built-in case
defaults does not move the reference; where a default changed after the recording, the saved
file states the old value explicitly (the tooth-stiffness bore: the old model used half the
root radius as the gear-body inner radius, `bore_diameter{1,2}_mm = r_f` below).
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


def test_coarse_agb_simulate_matches_the_reference():
    ref = json.loads((DATA / "agb_coarse_simulate_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_coarse_reference_case.toml"))
    res = jg.simulate(model, jg.LevelFlight(ref["accel_g"][0] * jg.G0),
                      duration=ref["duration"], transient=ref["transient"])
    s = jg.summarize(res)
    # 1e-7, not 1e-9: after the case-file reader became exact-decimal (a few inputs of the saved
    # case moved by one ulp) the adaptive controller takes a slightly different step sequence
    # in this run, and the fluctuation summaries move by its error (measured <= 1.1e-8)
    assert _mismatches(ref, {k: np.asarray(s[k])[None] for k in jg.SUMMARY_NAMES}, rtol=1e-7) == []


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
