"""Gear-train data model: topology checks (one-line errors naming the field), the layout of
the shafts from the meshes, speed ratios by hand, and the two-shaft case as a one-mesh train.
No model is built here (fast)."""

import dataclasses
import math

import pytest
from _train_fixtures import bearings, idler_train, pair, shaft, two_stage_train

import jaxgear as jg
from jaxgear.case import CaseError
from jaxgear.casefile import train_from_dict
from jaxgear.gear import geometry as geo
from jaxgear.train import Output, Train, TrainMesh, operating_centre_distance


def test_speed_ratios_two_stage_by_hand():
    z1, z2, z3, z4 = 23, 57, 25, 50
    lay = two_stage_train(teeth=(z1, z2, z3, z4)).layout()
    # two external meshes: two reversals; the compound shaft's gears turn together
    assert lay.ratios[1] == pytest.approx(-z1 / z2, rel=1e-15)
    assert lay.ratios[2] == pytest.approx((z1 / z2) * (z3 / z4), rel=1e-15)


def test_speed_ratios_idler_by_hand():
    # an idler reverses the sense but leaves the ratio z1/z3, whatever its own teeth
    for zi in (31, 41, 67):
        lay = idler_train(teeth=(23, zi, 57)).layout()
        assert lay.ratios[1] == pytest.approx(-23 / zi, rel=1e-15)
        assert lay.ratios[2] == pytest.approx(23 / 57, rel=1e-15)


def test_positions_follow_centre_distances_and_angles():
    lay = idler_train(gammas=(0.0, 60.0), teeth=(23, 41, 57)).layout()
    m = 4.25e-3  # spur, no profile shift: a = m (z1 + z2) / 2
    a1, a2 = m * (23 + 41) / 2, m * (41 + 57) / 2
    assert lay.positions[1] == pytest.approx((a1, 0.0), abs=1e-15)
    assert lay.positions[2] == pytest.approx(
        (a1 + a2 * math.cos(math.pi / 3), a2 * math.sin(math.pi / 3)), abs=1e-15)


@pytest.mark.parametrize("x", [(0.0, 0.0), (0.3, -0.1), (0.25, 0.4)])
def test_operating_centre_distance_matches_geometry(x):
    gp = dataclasses.replace(pair(23, 57, helix_deg=15.0), profile_shift1=x[0],
                             profile_shift2=x[1])
    g = geo.gear_pair(m_n=gp.module_n, alpha_n=gp.pressure_angle_n, beta=gp.helix_angle,
                      z1=23, z2=57, b=gp.face_width, x1=x[0], x2=x[1])
    assert operating_centre_distance(gp) == pytest.approx(float(g.a_w), rel=1e-13)


def test_given_positions_are_checked():
    t = idler_train()
    lay = t.layout()
    ok = dataclasses.replace(t.shafts[2], position=lay.positions[2])
    idler_train(shafts=(*t.shafts[:2], ok))  # consistent: accepted
    bad = dataclasses.replace(t.shafts[2], position=(lay.positions[2][0] + 1e-3,
                                                     lay.positions[2][1]))
    with pytest.raises(CaseError, match=r"^Train\.shafts\[2\]\.position = .*: the meshes put"):
        idler_train(shafts=(*t.shafts[:2], bad))


def test_loop_that_does_not_close_in_speed_is_refused():
    # three external gears in a triangle: the loop closes in position (equal centre distances,
    # 60 deg apart) but not in speed (three reversals): the train would lock
    t = idler_train(gammas=(0.0, 120.0), teeth=(40, 40, 40))
    m3 = TrainMesh("m3", "g_in", "g_out", pair(40, 40, gamma_deg=60.0))
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.pair\.teeth2 = 40: the loop of "
                                        r"meshes does not close in speed"):
        idler_train(gammas=(0.0, 120.0), teeth=(40, 40, 40), meshes=(*t.meshes, m3))


def _split_power(gamma_deg):
    """Input → two idlers (at ±45 deg) → output: a loop of four meshes (it closes at 45 deg)."""
    t = idler_train(teeth=(40, 40, 40))
    case = jg.cases.agb_linear()
    idler2 = shaft(case.driven_shaft, "idler2", [("g_idler2", "gear")])
    g = gamma_deg
    meshes = (TrainMesh("a1", "g_in", "g_idler", pair(40, 40, gamma_deg=45.0)),
              TrainMesh("a2", "g_in", "g_idler2", pair(40, 40, gamma_deg=-45.0)),
              TrainMesh("b1", "g_idler", "g_out", pair(40, 40, gamma_deg=-45.0)),
              TrainMesh("b2", "g_idler2", "g_out", pair(40, 40, gamma_deg=g)))
    return {"shafts": (*t.shafts, idler2), "meshes": meshes,
                "bearings": (*t.bearings, *bearings(case, "idler2", "i2"))}


def test_closed_loop_of_meshes_closes_or_is_refused():
    t = idler_train(teeth=(40, 40, 40), **_split_power(45.0))
    lay = t.layout()
    a = 4.25e-3 * 40
    assert lay.positions[2] == pytest.approx((a * math.sqrt(2.0), 0.0), abs=1e-15)
    assert lay.ratios[2] == pytest.approx(1.0, rel=1e-15)
    with pytest.raises(CaseError, match=r"^Train\.meshes\[3\]\.pair\.position_angle = .*: the "
                                        r"loop of meshes does not close: mesh 'b2' puts shaft "
                                        r"'output' at"):
        idler_train(teeth=(40, 40, 40), **_split_power(40.0))


def test_mesh_between_gears_on_the_same_shaft_is_refused():
    t = two_stage_train()
    bad = TrainMesh("stage2", "g3", "g2", pair(25, 57))
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.gear_b = 'g2': is on the same "
                                        r"shaft 'counter' as gear_a 'g3'"):
        two_stage_train(meshes=(t.meshes[0], bad))


def test_unknown_gear_is_refused():
    t = idler_train()
    bad = dataclasses.replace(t.meshes[1], gear_b="g_pad")
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.gear_b = 'g_pad': unknown gear; "):
        idler_train(meshes=(t.meshes[0], bad))


def test_shaft_without_bearing_is_refused():
    t = idler_train()
    brg = tuple(b for b in t.bearings if b.shaft != "idler")
    with pytest.raises(CaseError, match=r"^Train\.shafts\[1\]\.name = 'idler': no bearing holds "
                                        r"this shaft"):
        idler_train(bearings=brg)


def test_other_topology_errors_name_the_field():
    t = idler_train()
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.pair\.teeth1 = 40: gear 'g_idler' "
                                        r"has 41 teeth"):
        idler_train(meshes=(t.meshes[0], dataclasses.replace(
            t.meshes[1], pair=dataclasses.replace(t.meshes[1].pair, teeth1=40))))
    with pytest.raises(CaseError, match=r"^Train\.meshes\[1\]\.gear_a = 'g_out': gear_a must be "
                                        r"the driving gear"):
        idler_train(meshes=(t.meshes[0], dataclasses.replace(
            t.meshes[1], gear_a="g_out", gear_b="g_idler",
            pair=pair(57, 41, gamma_deg=240.0))))
    with pytest.raises(CaseError, match=r"^Train\.outputs = .*exactly one output must be the "
                                        r"reaction output"):
        idler_train(outputs=(Output("a", "output"), Output("b", "idler", node="feature3")))
    with pytest.raises(CaseError, match=r"^Train\.bearings\[2\]\.shaft = 'lay': unknown shaft"):
        idler_train(bearings=(*t.bearings[:2], dataclasses.replace(t.bearings[2], shaft="lay"),
                              *t.bearings[3:]))


def test_case_as_one_mesh_train_and_train_file_alias():
    case = jg.cases.agb_linear()
    t = Train.from_case(case)
    assert [s.name for s in t.shafts] == ["driving", "driven"]
    assert t.meshes[0].pair == case.gear_pair and t.bearings == case.bearings
    lay = t.layout()
    assert lay.ratios == (1.0, -case.gear_pair.teeth1 / case.gear_pair.teeth2)
    # a two-shaft case file reads as the same one-mesh train
    from jaxgear.casefile import case_to_dict

    assert train_from_dict(case_to_dict(case)) == t


def test_train_file_round_trip(tmp_path):
    """A train written in the case-file layout (unit-suffixed keys) reads back equal."""
    from jaxgear.casefile import _to_toml_value, _toml_dumps

    t = idler_train()
    text = _toml_dumps({"jaxgear_version": 1, **_to_toml_value(t)})
    p = tmp_path / "idler.toml"
    p.write_text(text)
    assert "[[meshes]]" in text and "gear_a = " in text
    assert jg.load_train(p) == t


def test_train_file_errors_name_the_key(tmp_path):
    from jaxgear.casefile import _to_toml_value, _toml_dumps

    t = idler_train()
    data = {"jaxgear_version": 1, **_to_toml_value(t)}
    data["meshes"][1]["gear_b"] = "g_pad"
    with pytest.raises(CaseError, match=r"^train: meshes\[1\]\.gear_b = 'g_pad': unknown gear"):
        train_from_dict(data)
    data = {"jaxgear_version": 1, **_to_toml_value(t)}
    data["shafts"][1]["gears"][0]["node"] = "feature3"
    p = tmp_path / "bad.toml"
    p.write_text(_toml_dumps(data))
    with pytest.raises(CaseError, match=r"bad\.toml: shafts\[1\]\.gears\[0\]\.node = 'feature3': "
                                        r"the node of a gear must be of kind 'gear_mesh'"):
        jg.load_train(p)
