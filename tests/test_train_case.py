"""The built-in three-shaft accessory train (jaxgear.cases.TRAINS): layout, speeds and mesh
phase by hand; its model builds and carries every shaft, mesh and bearing."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.train import Train


def test_accessory_train_layout_speeds_and_phase_by_hand():
    t = jg.cases.TRAINS["accessory_train"]()
    assert isinstance(t, Train) and "accessory_train" not in jg.cases.BUILTIN
    lay = t.layout()
    # idler ratio −23/41, pad +23/57 (the AGB's driven speed, the input's sense)
    assert lay.ratios == pytest.approx((1.0, -23 / 41, 23 / 57), rel=1e-14)
    m_t = 4.25e-3 / math.cos(math.radians(15.0))
    a1, a2 = 0.5 * m_t * (23 + 41), 0.5 * m_t * (41 + 57)  # x = 0: standard centre distances
    g2 = math.radians(40.0)
    assert lay.positions[1] == pytest.approx((a1, 0.0), abs=1e-12)
    assert lay.positions[2] == pytest.approx((a1 + a2 * math.cos(g2), a2 * math.sin(g2)),
                                             abs=1e-12)
    # no profile shift: the teeth are half a pitch thick at the pitch circle, so the idler's
    # second mesh is Δφ = (z/2π)(γ2 − γ1 − π) + 1/2 = 41 (40 − 180)/360 + 1/2 (mod 1)
    assert t.mesh_phases()[1] == pytest.approx((41 * (40.0 - 180.0) / 360.0 + 0.5) % 1.0,
                                               abs=1e-12)
    assert [m.pair.helix_angle for m in t.meshes] == pytest.approx(
        [math.radians(15.0), -math.radians(15.0)])
    assert [b.shaft for b in t.bearings] == ["input"] * 2 + ["idler"] * 2 + ["pad"] * 2


@pytest.mark.slow
def test_accessory_train_builds_and_balances():
    """Measured ~40 s (two potential-energy meshes, rigid ground; statics only)."""
    t = jg.cases.TRAINS["accessory_train"]()
    model = jg.build(t)
    assert model.mesh_names == ("input_idler", "idler_pad")
    assert model.mesh_frequencies == pytest.approx((23 * 25.0, 23 * 25.0))
    assert len(model.bearings) == 6 and model.n_shafts == 3
    q = np.asarray(jg.static_equilibrium(model, jg.LevelFlight(accel=0.0, gravity=0.0)))
    # the idler passes the input stage's normal force on unchanged (one torque, one base
    # radius on the idler): F_n = T_in/(r_b1 cos β_b) in both meshes
    f = []
    for el, d in zip(model.meshes, model.meshes_dofs):  # the mean mesh (no TE) of the statics
        q12 = jnp.asarray(q[np.asarray(d)])
        V = np.asarray(el.mesh.projection(el.mesh.center_distance_offset(q12)))
        f.append(-float(np.asarray(el.static_force(q12)) @ V / (V @ V)))
    alpha_t = math.atan(math.tan(math.radians(25.0)) / math.cos(math.radians(15.0)))
    rb1 = 0.5 * 23 * 4.25e-3 / math.cos(math.radians(15.0)) * math.cos(alpha_t)
    beta_b = math.atan(math.tan(math.radians(15.0)) * math.cos(alpha_t))
    fn = float(model.input_torque) / (rb1 * math.cos(beta_b))
    assert f == pytest.approx([fn, fn], rel=1e-6)
