"""Regression: the AGB overload sweep reproduces the summaries recorded before the model was
made of composable parts (tests/data/, written by the code at 8e3cf2a) to 1e-9 relative.

The cases are read from the saved TOML files, so a later change of the built-in case
defaults does not move the reference.
"""

import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg

DATA = pathlib.Path(__file__).parent / "data"


def _compare(ref: dict, summary: dict) -> None:
    bad = []
    for name in jg.SUMMARY_NAMES:
        want = np.asarray(ref["summary"][name], dtype=np.float64)
        got = np.asarray(summary[name], dtype=np.float64)
        scale = max(float(np.max(np.abs(want))), 1e-300)
        err = float(np.max(np.abs(got - want))) / scale
        if not err <= 1e-9:
            bad.append(f"{name}: relative error {err:.2e}")
    assert not bad, "; ".join(bad)


def test_coarse_agb_simulate_matches_the_reference():
    ref = json.loads((DATA / "agb_coarse_simulate_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_coarse_reference_case.toml"))
    res = jg.simulate(model, jg.LevelFlight(ref["accel_g"][0] * jg.G0),
                      duration=ref["duration"], transient=ref["transient"])
    s = jg.summarize(res)
    _compare(ref, {k: np.asarray(s[k])[None] for k in jg.SUMMARY_NAMES})


@pytest.mark.slow
def test_coarse_agb_sweep_matches_the_reference():
    ref = json.loads((DATA / "agb_coarse_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_coarse_reference_case.toml"))
    sw = jg.sweep(model, accel_g=jnp.asarray(ref["accel_g"]), keep_responses=False,
                  duration=ref["duration"], transient=ref["transient"])
    _compare(ref, sw.summary)


@pytest.mark.slow
def test_agb_overload_sweep_matches_the_reference():
    ref = json.loads((DATA / "agb_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "agb_reference_case.toml"))
    sw = jg.sweep(model, accel_g=jnp.asarray(ref["accel_g"]), keep_responses=False)
    _compare(ref, sw.summary)


@pytest.mark.slow
def test_rig_arm_speed_sweep_matches_the_reference():
    """The centrifuge rig at 0 / 33.8 / 47.9 / 58.6 r/min (experiments/centrifuge_validation.py)."""
    import equinox as eqx

    ref = json.loads((DATA / "rig_sweep_reference.json").read_text())
    model = jg.build(jg.load_case(DATA / "rig_reference_case.toml"))
    speeds = jnp.asarray(ref["speeds_rpm"])
    man = eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed_rpm=s))(speeds)
    sw = jg.sweep(model, maneuvers=man, keep_responses=False)
    _compare(ref, sw.summary)
