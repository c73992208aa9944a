"""Gear trains in static equilibrium, against hand statics: torque and speed ratios through a
two-stage train and through an idler, the mesh forces that carry them, and the bearing
reactions of an idler shaft (the vector sum of its two mesh forces). Rigid ground (and once a
box casing), ISO 6336 mesh stiffness, no gravity: the hand results hold exactly (to the Newton
tolerance).

Measured (2 shared cores, with their module fixtures: build + static-equilibrium compile):
two-stage 27 s, idler 13 s, two outputs 13 s, box casing 52 s; so the tests are in the
slow tier.
"""

import math

import numpy as np
import pytest
from _train_fixtures import idler_train, two_stage_train

import jaxgear as jg
from jaxgear import build_train

pytestmark = pytest.mark.slow

ALPHA = math.radians(25.0)  # the AGB's normal pressure angle; spur, no profile shift
M_N = 4.25e-3


def _rb(z):
    return 0.5 * M_N * z * math.cos(ALPHA)


def _static(train):
    model = build_train(train)
    q = np.asarray(jg.static_equilibrium(model, jg.LevelFlight(accel=0.0, gravity=0.0)))
    return model, q


def _mesh_out(model, q, k, name):
    el, dofs = model.meshes[k], np.asarray(model.meshes_dofs[k])
    return float(el.outputs(0.0, q[dofs], np.zeros(12))[name])


def _mesh_force(model, q, k):
    return _mesh_out(model, q, k, "force_normal")


def _bearing_load(b, q):
    x = q[np.asarray(b.shaft_dofs)]
    if b.casing_dofs is not None:
        x = x - q[np.asarray(b.casing_dofs)]
    return np.asarray(b.fold_linearisation()[0]) @ x


@pytest.fixture(scope="module")
def two_stage():
    teeth = (23, 57, 25, 50)
    return teeth, *_static(two_stage_train(teeth=teeth))


@pytest.fixture(scope="module")
def idler():
    teeth, gammas = (23, 41, 57), (0.0, 60.0)
    return teeth, gammas, *_static(idler_train(teeth=teeth, gammas=gammas))


def test_two_stage_torque_and_speed_ratios(two_stage):
    (z1, z2, z3, z4), model, q = two_stage
    w = np.asarray(model.spin) / float(model.speed)
    assert w == pytest.approx([1.0, -z1 / z2, z1 * z3 / (z2 * z4)], rel=1e-14)
    T_in = float(model.input_torque)
    T_out = float(model.load_stiffness) * q[model.output_dof]  # the load coupling's torque
    assert T_out == pytest.approx(T_in * (z2 / z1) * (z4 / z3), rel=1e-9)
    # power balance: what the coupling absorbs is what the input puts in
    assert T_out * float(model.spin[2]) == pytest.approx(T_in * float(model.speed), rel=1e-9)
    # each mesh carries its stage's torque: F_n = T / r_b (spur)
    assert _mesh_force(model, q, 0) == pytest.approx(T_in / _rb(z1), rel=1e-9)
    assert _mesh_force(model, q, 1) == pytest.approx(T_in * (z2 / z1) / _rb(z3), rel=1e-9)
    # the element of each mesh runs at its own mesh frequency z_a |Ω_a| / 2π
    f_in = float(model.speed) / (2 * math.pi)
    assert float(model.meshes[1].mesh.f_m) == pytest.approx(z3 * f_in * z1 / z2, rel=1e-14)
    # the second stage's driver turns about −z: it loads the element's reverse flank
    assert (model.meshes[0].mesh.flank, model.meshes[1].mesh.flank) == (1, -1)


def test_idler_torque_ratio_and_bearing_reactions(idler):
    _check_idler(*idler)


def test_idler_on_a_flexible_box_casing():
    """The same hand statics with the bearings in a (coarse) box casing: the bearing loads are
    then journal minus bore, and still balance the mesh forces. Measured 33-52 s."""
    import dataclasses

    box = dataclasses.replace(jg.cases.agb_linear().casing, center=(0.125, 0.06, 0.08),
                              size=(0.42, 0.38, 0.16), bore_radii=(0.04, 0.04) + (0.045,) * 4,
                              mesh_size=0.04)
    teeth, gammas = (23, 41, 57), (0.0, 60.0)
    model, q = _static(idler_train(teeth=teeth, gammas=gammas, casing=box))
    assert model.measurement_dofs is not None and len(model.substructures) == 4
    _check_idler(teeth, gammas, model, q)


def _check_idler(teeth, gammas, model, q):
    (z1, zi, z3), (g1, g2) = teeth, gammas
    T_in = float(model.input_torque)
    T_out = float(model.load_stiffness) * q[model.output_dof]
    assert T_out == pytest.approx(T_in * z3 / z1, rel=1e-9)  # the idler's teeth drop out
    F = T_in / _rb(z1)
    # the idler carries no torque: both of its meshes carry the same normal force
    assert _mesh_force(model, q, 0) == pytest.approx(F, rel=1e-9)
    assert _mesh_force(model, q, 1) == pytest.approx(F, rel=1e-9)

    def normal(k, gamma_deg, flank, za, zb):
        # the flank normal at the operating pressure angle of the instantaneous centre
        # distance a + Δa (Δa: the mesh's static centre-distance offset), cos α_w = a cos α/a_w
        a = 0.5 * M_N * (za + zb)
        alpha = math.acos(a * math.cos(ALPHA) / (a + _mesh_out(model, q, k,
                                                               "center_distance_offset")))
        g = math.radians(gamma_deg)
        ec, et = np.array([math.cos(g), math.sin(g)]), np.array([-math.sin(g), math.cos(g)])
        return math.sin(alpha) * ec + flank * math.cos(alpha) * et

    n1, n2 = normal(0, g1, +1, z1, zi), normal(1, g2, -1, zi, z3)
    # on the idler: +F n1 as the driven gear of mesh 1 (input turns about +z), −F n2 as the
    # driving gear of mesh 2 (the idler turns about −z: reverse flank)
    expected = F * n1 - F * n2
    idler_bearings = [b for b in model.bearings if b.name.startswith("i_")]
    total = sum(_bearing_load(b, q)[:2] for b in idler_bearings)
    assert total == pytest.approx(expected, rel=1e-9, abs=1e-9 * F)
    # and the input and output shafts each carry their one mesh force
    total_in = sum(_bearing_load(b, q)[:2] for b in model.bearings if b.name.startswith("in_"))
    assert total_in == pytest.approx(-F * n1, rel=1e-9, abs=1e-9 * F)
    total_out = sum(_bearing_load(b, q)[:2] for b in model.bearings if b.name.startswith("o_"))
    assert total_out == pytest.approx(F * n2, rel=1e-9, abs=1e-9 * F)


def test_two_outputs_share_the_power_as_given():
    """An accessory pad of given power on the idler, the reaction output takes the rest."""
    from jaxgear.train import Output

    P_pad = 1.0e5  # W, a third of the input power
    t = idler_train(outputs=(Output("main", "output", reaction=True),
                             Output("pad", "idler", power=P_pad)))
    model, q = _static(t)
    P_in = float(model.power)
    w = np.asarray(model.spin)
    T_c = float(model.load_stiffness) * q[model.output_dof]
    assert T_c * w[2] == pytest.approx(P_in - P_pad, rel=1e-9)
    # the idler passes on its input torque less the pad's: F_2 r_bi = F_1 r_bi − P_pad/|Ω_i|
    F1 = float(model.input_torque) / _rb(23)
    assert _mesh_force(model, q, 0) == pytest.approx(F1, rel=1e-9)
    assert _mesh_force(model, q, 1) == pytest.approx(F1 - P_pad / abs(w[1]) / _rb(41), rel=1e-9)
