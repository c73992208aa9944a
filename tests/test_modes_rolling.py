"""Modes of a model with rolling bearings (docs/modes.md): the bearings enter with their
tangent stiffness at the loaded static state, whatever linearisation the gearbox folds into
its linear operators (the split is exact, so the modes cannot depend on it)."""

import dataclasses

import numpy as np
import pytest

import jaxgear as jg


@pytest.mark.slow  # two static equilibria and eigenproblems of the rolling-bearing rig
def test_modes_do_not_depend_on_the_folded_linearisation():
    case = dataclasses.replace(jg.cases.centrifuge_rig(), casing=jg.RigidCasing())
    model = jg.build(case)
    man = jg.LevelFlight(10 * jg.G0)
    # the loaded model folds the tangent at the static state instead of the reference
    # linearisation (1e8 N/m here, against a tangent of 1e7 N/m): same physics
    loaded = jg.loaded_model(model, man)
    assert not np.allclose(np.asarray(loaded.bearings[0].K_fold),
                           np.asarray(model.bearings[0].K_fold), rtol=0.5)
    a = jg.modes(model, maneuver=man, max_frequency=3000.0)
    b = jg.modes(loaded, maneuver=man, max_frequency=3000.0)
    assert a.frequency.shape == b.frequency.shape and a.frequency.size >= 6
    np.testing.assert_allclose(a.frequency, b.frequency, rtol=1e-6)
    # the rig has bearing modes: modes whose strain energy is mostly in the bearings
    bi = [i for i, p in enumerate(a.parts) if p.startswith("bearing")]
    assert a.strain_fraction[:, bi].sum(axis=1).max() > 0.9
