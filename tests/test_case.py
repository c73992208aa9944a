"""Case data model: TOML round trip of the built-in cases, the example case, and validation."""

import dataclasses
import gc
import math
import pathlib

import pytest
import tomllib

import jaxgear as jg
from jaxgear.case import CaseError
from jaxgear.casefile import case_from_dict, case_reference, case_to_toml, load_case, save_case

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(jg.cases.BUILTIN))
def test_builtin_round_trip_exact(name, tmp_path):
    case = jg.cases.get(name)
    p = tmp_path / f"{name}.toml"
    save_case(case, p)
    back = load_case(p)
    assert back == case  # dataclass equality: every float bit for bit
    assert p.read_text().startswith("jaxgear_version = 1\n")


def test_builtin_case_files_load_equal():
    # jaxgear/cases/NAME.toml for every built-in case, written by save_case (`jaxgear cases
    # --save jaxgear/cases`): each loads back equal to its factory
    files = sorted(p.stem for p in (ROOT / "jaxgear" / "cases").glob("*.toml"))
    assert files == sorted(jg.cases.BUILTIN)
    for name in files:
        assert load_case(ROOT / "jaxgear" / "cases" / f"{name}.toml") == jg.cases.get(name), name


def _bearing_seat(case, b):
    """(journal diameter at the bearing's shaft node, casing bore diameter) of bearing `b`."""
    shaft = case.driving_shaft if b.shaft == "driving" else case.driven_shaft
    z = next(n.z for n in shaft.nodes if n.name == b.shaft_node)
    start = 0.0
    for seg in shaft.segments:
        if start <= z <= start + seg.length:
            break
        start += seg.length
    i = [x.name for x in case.bearings].index(b.name)
    return seg.d_outer, 2.0 * case.casing.bore_radii[i]


def test_builtin_cases_have_rolling_bearings_sized_to_their_journals():
    from jaxgear.bearing_catalogue import lookup

    expected = {"agb": ("6208", "NU208", "NU210", "6210"), "centrifuge_rig": ("6204",) * 4}
    for name, designations in expected.items():
        rolling, linear = jg.cases.get(name), jg.cases.get(f"{name}_linear")
        assert rolling.name == name and linear.name == f"{name}_linear"
        assert tuple(b.designation for b in rolling.bearings) == designations
        assert all(isinstance(b, jg.BallBearing if d[0] == "6" else jg.RollerBearing)
                   for b, d in zip(rolling.bearings, designations, strict=True))
        assert all(type(b) is jg.Bearing for b in linear.bearings)
        assert all(b.clearance > 0 for b in rolling.bearings)  # operating clearance, no preload
        # sized to the journals: the catalogue bore is the shaft's diameter at the bearing
        # node, the outer diameter the casing's bore
        for b in rolling.bearings:
            d, D = lookup(b.designation)["d"], lookup(b.designation)["D"]
            assert _bearing_seat(rolling, b) == pytest.approx((d, D), rel=1e-12), (name, b.name)
        # the same gearbox otherwise: only the bearings, the name and the description differ
        same = dataclasses.replace(linear, name=name, description=rolling.description,
                                   bearings=rolling.bearings)
        assert same == rolling
        assert "Rolling bearings" in rolling.description
        assert "Linear bearings" in linear.description
        # the *_rolling names are aliases of the built-in cases
        alias = jg.cases.get(f"{name}_rolling")
        assert jg.cases.ALIASES[alias.name] == name
        assert dataclasses.replace(alias, name=name, description=rolling.description) == rolling
    # the command line's default case (`jaxgear run` with no case) is the rolling-bearing AGB
    from jaxgear import cli

    assert cli._parser().parse_args(["run"]).case == "agb"


def test_builtin_linear_cases_keep_the_recorded_bearings():
    # the springs every recorded linear-bearing result used (tests/data/, benchmarks/README.md,
    # experiments/README.md): AGB 5e8 N/m radial, the rig 1.5e8 N/m
    for name, k_r, k_a, k_t in (("agb_linear", 5e8, 2e8, 5e4),
                                ("centrifuge_rig_linear", 1.5e8, 5e7, 1e4)):
        for b in jg.cases.get(name).bearings:
            assert (b.k_radial, b.k_axial, b.k_tilt, b.k_torsion) == (k_r, k_a, k_t, 0.0), name


def test_round_trip_awkward_values(tmp_path):
    # values whose mm / um / deg conversions do not divide back exactly, and odd strings
    case = jg.cases.centrifuge_rig()
    gp = dataclasses.replace(case.gear_pair, module_n=0.0021234567891234, helix_angle=math.radians(12.3456789),
                             backlash=1.23456789e-4, te_amplitudes=(3.3e-7, 1.1e-7), te_phases=(0.1, 0.7))
    case = dataclasses.replace(case, gear_pair=gp, description='quotes " \\ back\nslash\ttab é µ')
    p = tmp_path / "c.toml"
    save_case(case, p)
    assert load_case(p) == case
    assert tomllib.loads(case_to_toml(case))["gear_pair"]["module_n_mm"] == pytest.approx(2.1234567891234, rel=1e-15)


def test_example_case_loads():
    case = load_case(ROOT / "examples" / "helical_reducer.toml")
    assert case.name == "helical_reducer"
    assert case.gear_pair.module_n == pytest.approx(2e-3, rel=1e-15)
    assert case.gear_pair.helix_angle == pytest.approx(math.radians(10.0), rel=1e-15)
    assert case.operating.speed == pytest.approx(3000 * 2 * math.pi / 60, rel=1e-15)
    assert case.operating.power == pytest.approx(1500.0, rel=1e-15)
    assert case.casing.size == pytest.approx((0.22, 0.17, 0.06), rel=1e-15)


def test_reference_page_is_current():
    # docs/case-file.md is generated from the data model; regenerate with
    # python -c "import jaxgear.casefile as c; open('docs/case-file.md','w').write(c.case_reference())"
    assert (ROOT / "docs" / "case-file.md").read_text() == case_reference()
    ref = case_reference()
    for key in ("module_n_mm", "speed_rpm", "power_kW", "k_radial_N_per_m", "mesh_size_mm", "duration_s"):
        assert f"`{key}`" in ref


def _write_modified(tmp_path, old, new):
    text = case_to_toml(jg.cases.centrifuge_rig_linear())  # linear bearings: k_radial etc.
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "old, new, match",
    [
        ("module_n_mm = 2.0", 'module_n_mm = "two"', r"bad\.toml: gear_pair\.module_n_mm = 'two': expected a number"),
        ("module_n_mm = 2.0", "module_n_in = 2.0", r"bad\.toml: gear_pair\.module_n_in: wrong unit: field 'module_n' is given in mm; write it as 'module_n_mm'"),
        ("module_n_mm = 2.0", "module_n = 0.002", r"gear_pair\.module_n: wrong unit"),
        ("teeth1 = 17", "teeth1 = 17.5", r"gear_pair\.teeth1 = 17\.5: expected an integer"),
        # validation errors in the file's own keys and units, the value as written
        ("d_inner_mm = 0.0", "d_inner_mm = 30.0", r"bad\.toml: driving_shaft\.segments\[0\]\.d_inner_mm = 30\.0: must be smaller than d_outer_mm = 20$"),
        ("k_radial_N_per_m = 150000000.0", "k_radial_N_per_m = -1.0", r"bad\.toml: bearings\[0\]\.k_radial_N_per_m = -1\.0: must be a finite number > 0$"),
        ("speed_rpm = 1500.0", "speed_rpm = 0", r"bad\.toml: operating\.speed_rpm = 0: must be a finite number > 0$"),
        ("pressure_angle_n_deg = 20.0", "pressure_angle_n_deg = 50", r"gear_pair\.pressure_angle_n_deg = 50: must be below 45 deg$"),
        ("z_mm = 45.0", "z_mm = 2000", r"driving_shaft\.nodes\[1\]\.z_mm = 2000\.0: node 'bearing1' lies beyond the shaft end at 140 mm$"),
        ("teeth1 = 17", "teth1 = 17", r"gear_pair: unknown field\(s\) \['teth1'\] in GearPair \(did you mean 'teeth1'\?\); known fields are \['module_n_mm'"),
        # the load-factor vector: three finite numbers in g
        ("load_factor_g = [0.0, 0.0, 0.0]", "load_factor_g = [0.0, 5.0]", r"operating\.load_factor_g = \[0\.0, 5\.0\]: needs 3 values \(body x, y, z\), got 2$"),
        ("load_factor_g = [0.0, 0.0, 0.0]", "load_factor_g = [0.0, nan, 5]", r"operating\.load_factor_g = \[0\.0, nan, 5\]: must be finite numbers$"),
        ("load_factor_g = [0.0, 0.0, 0.0]", "load_factor_g = [0.0, inf, 5]", r"operating\.load_factor_g = \[0\.0, inf, 5\]: must be finite numbers$"),
        ("load_factor_g = [0.0, 0.0, 0.0]", 'load_factor_g = ["x", 0, 0]', r"operating\.load_factor_g\[0\] = 'x': expected a number$"),
        ("load_factor_g = [0.0, 0.0, 0.0]", "load_factor_g = 5", r"operating\.load_factor_g = 5: expected a list$"),
        ("jaxgear_version = 1", "jaxgear_version = 7", r"jaxgear_version = 7 is not supported"),
        ('name = "centrifuge_rig_linear"', 'name = "centrifuge_rig_linear"\ncolour = "red"', r"unknown field\(s\) \['colour'\] in Case"),
        ('type = "box"', 'type = "Sphere"', r"casing\.type: unknown casing type 'Sphere'; known types are 'box', 'matrix', 'mesh'"),
        ('type = "box"', 'type = "Box"', r"casing\.type: unknown casing type 'Box'; .* \(did you mean 'box'\?\)$"),
        ('type = "linear"', 'type = "lineer"', r"bearings\[0\]\.type: unknown bearing type 'lineer'; known types are .*'linear'.* \(did you mean 'linear'\?\)"),
        ("[operating]", "[operating]\nspeed_rpm = 1.0", r"malformed TOML"),
    ],
)
def test_bad_case_file_names_file_and_field(tmp_path, old, new, match):
    p = _write_modified(tmp_path, old, new)
    with pytest.raises(CaseError, match=match) as e:
        load_case(p)
    assert str(e.value).startswith(str(p))
    assert "\n" not in str(e.value)


def test_missing_file():
    with pytest.raises(CaseError, match=r"nope\.toml: no such case file"):
        load_case("nope.toml")


def test_shaft_without_a_power_node(tmp_path):
    p = _write_modified(tmp_path, 'kind = "power_input"', 'kind = "measurement"')
    with pytest.raises(CaseError, match=r"bad\.toml: driving_shaft\.nodes = \['input', .*\]: no condensation "
                       r"node of kind 'power_input'; the driving shaft needs one$"):
        load_case(p)


def test_missing_field(tmp_path):
    p = _write_modified(tmp_path, "teeth1 = 17\n", "")
    with pytest.raises(CaseError, match=r"gear_pair: missing field 'teeth1'"):
        load_case(p)


def test_registry_finds_types_by_subclass_and_rejects_abstract():
    assert sorted(jg.CasingSpec.spec_types()) == ["box", "matrix", "mesh", "rigid"]
    # the package's own bearing type (test files may define more in the same process)
    types = jg.BearingSpec.spec_types()
    assert types["linear"] is jg.Bearing
    assert all(issubclass(c, jg.BearingSpec) for c in types.values())
    assert jg.CasingSpec.spec_type("BoxCasing") is jg.BoxCasing  # old names stay valid
    assert jg.CasingSpec.spec_type(None) is jg.BoxCasing
    assert jg.BearingSpec.spec_type(None) is jg.Bearing
    with pytest.raises(TypeError, match="BearingSpec is abstract"):
        jg.BearingSpec("b", "driving", "n", "n")
    with pytest.raises(CaseError, match=r"unknown casing type 'mash'; .*did you mean 'mesh'\?"):
        jg.CasingSpec.spec_type("mash")


def _read_with_a_new_casing_type():
    # a casing type defined here (not in jaxgear): found by subclass traversal, read from TOML
    @dataclasses.dataclass(frozen=True)
    class PlateCasing(jg.CasingSpec):
        thickness: float = dataclasses.field(metadata={"unit": "mm", "doc": "t"}, default=0.005)
        type_name = "plate"

    data = tomllib.loads(case_to_toml(jg.cases.centrifuge_rig()))
    data["casing"] = {"type": "plate", "thickness_mm": 7}
    casing = case_from_dict(data).casing
    return casing == PlateCasing(thickness=0.007), "plate" in case_reference()


def _clash():
    @dataclasses.dataclass(frozen=True)
    class Widget(jg.case.ElementSpec):
        type_name = "w"

    @dataclasses.dataclass(frozen=True)
    class OtherWidget(Widget):
        type_name = "v"
        type_aliases = ("w",)

    try:
        Widget.spec_types()
    except TypeError as e:
        return str(e)
    return ""


def test_new_spec_type_defined_outside_the_package_is_readable():
    read_back, listed = _read_with_a_new_casing_type()
    assert read_back
    assert not listed  # the generated page lists the package's own types only
    gc.collect()  # the local class is gone again: the registry holds no state of its own
    assert sorted(jg.CasingSpec.spec_types()) == ["box", "matrix", "mesh", "rigid"]
    assert "type name 'w' is claimed by both" in _clash()


def test_floating_bearings_and_rigid_casing_load_from_toml(tmp_path):
    # the locating/floating arrangement on rigid ground, with a third bearing on the driving
    # shaft: any number of bearings per shaft, written by hand as a user would
    text = case_to_toml(jg.cases.centrifuge_rig_linear())
    data = tomllib.loads(text)
    b = data["bearings"]
    b[1]["k_axial_N_per_m"] = 0  # floating
    b[3]["k_axial_N_per_m"] = 0
    b[3]["k_tilt_Nm_per_rad"] = 0  # floating and self-aligning
    del b[0]["type"]  # no type: linear, as in older files
    b.append({**b[0], "name": "extra"})
    data["casing"] = {"type": "rigid"}
    back = case_from_dict(data)
    assert isinstance(back.casing, jg.RigidCasing)
    assert [x.k_axial for x in back.bearings][1::2] == [0.0, 0.0]
    assert back.bearings[3].k_tilt == 0.0
    assert len(back.bearings) == 5 and type(back.bearings[0]) is jg.Bearing
    p = tmp_path / "floating.toml"
    save_case(back, p)
    assert load_case(p) == back
    assert '[casing]\ntype = "rigid"\n' in p.read_text()


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda b: b[:0], r"Case\.bearings = \(\): a case needs at least one bearing"),
        (lambda b: (*b, b[0]), r"Case\.bearings = \[.*\]: bearing names must be unique"),
        (lambda b: b[:2], r"Case\.bearings = \['bearing1', 'bearing2'\]: no bearing holds the driven shaft"),
        (lambda b: (dataclasses.replace(b[0], k_radial=0.0), *b[1:]),
         r"Bearing\.k_radial = 0\.0: must be a finite number > 0"),
        (lambda b: (dataclasses.replace(b[0], k_axial=-1.0), *b[1:]),
         r"Bearing\.k_axial = -1\.0: must be a finite number >= 0"),
        (lambda b: b[:3], r"Case\.casing\.bore_radii = .*: needs 3 radii \(one per bearing\)"),
    ],
)
def test_bearing_set_validation(change, match):
    case = jg.cases.centrifuge_rig_linear()
    with pytest.raises(CaseError, match=match):
        dataclasses.replace(case, bearings=change(case.bearings))


def test_generated_files_print_the_short_decimal():
    # the rig's 100 um backlash and 1500 rpm print as 100.0 and 1500.0, not 100.00000000000001
    text = case_to_toml(jg.cases.centrifuge_rig())
    assert "\nbacklash_um = 100.0\n" in text
    assert "\nspeed_rpm = 1500.0\n" in text
    assert "\nhelix_angle_deg = 15.0\n" in case_to_toml(jg.cases.agb())
    # a decimal written in a unit loads as the Python literal of its SI value, and is written
    # back as the same short decimal
    for lit, unit, si in [("100", "um", 100e-6), ("0.1", "mm", 0.1e-3), ("4.25", "mm", 4.25e-3),
                          ("1.23", "um", 1.23e-6), ("180", "um", 180e-6), ("70", "mm", 70e-3),
                          ("3.68", "um", 3.68e-6), ("15", "deg", math.radians(15.0)),
                          ("5", "g", 5 * jg.G0), ("71", "GPa", 71e9)]:
        field = {"um": "backlash_um", "mm": "module_n_mm", "deg": "helix_angle_deg",
                 "g": "load_factor_g", "GPa": "E_GPa"}[unit]
        case = jg.cases.centrifuge_rig()
        data = tomllib.loads(case_to_toml(case))
        table = {"um": data["gear_pair"], "mm": data["gear_pair"], "deg": data["gear_pair"],
                 "g": data["operating"], "GPa": data["gear_pair"]["material"]}[unit]
        table[field] = [float(lit), 0.0, 0.0] if unit == "g" else float(lit)
        back = case_from_dict(data)
        obj = {"g": back.operating, "GPa": back.gear_pair.material}.get(unit, back.gear_pair)
        got = getattr(obj, field.rsplit("_", 1)[0])
        assert (got[0] if unit == "g" else got) == si, (lit, unit)
        again = tomllib.loads(case_to_toml(back))
        table = {"g": again["operating"], "GPa": again["gear_pair"]["material"]}.get(unit, again["gear_pair"])
        assert (table[field][0] if unit == "g" else table[field]) == float(lit)
        assert f"{field} = {float(lit)!r}" in case_to_toml(back) or unit == "g"


def test_unit_conversion_round_trips_random_values_exactly(tmp_path):
    # every float comes back bit for bit through the shortest decimal, whatever its digits
    import random

    rng = random.Random(0)
    values = [rng.uniform(1e-7, 1.0) * 10 ** rng.randint(-3, 3) for _ in range(200)]
    case = jg.cases.centrifuge_rig()
    gp = dataclasses.replace(case.gear_pair, te_amplitudes=tuple(values[:100]),
                             te_phases=tuple(values[100:]))
    op = dataclasses.replace(case.operating, load_factor=tuple(values[:3]), speed=values[3])
    case = dataclasses.replace(case, gear_pair=gp, operating=op)
    p = tmp_path / "r.toml"
    save_case(case, p)
    assert load_case(p) == case


def test_subclass_of_a_concrete_type_does_not_inherit_its_names():
    @dataclasses.dataclass(frozen=True)
    class Family(jg.case.ElementSpec):
        family = "widget"
        type_name = "a"
        type_aliases = ("A",)

    @dataclasses.dataclass(frozen=True)
    class Special(Family):
        type_name = "b"

    assert Family.spec_type("A") is Family and Family.spec_type("b") is Special
    assert Special.type_names() == ("b",)
    with pytest.raises(CaseError, match=r"unknown widget type 'B'; known types are 'a', 'b' \(did you mean 'b'\?\)"):
        Family.spec_type("B")


@pytest.mark.parametrize(
    "casing",
    [
        jg.RigidCasing(),
        jg.MeshCasing(path="housing.msh", bore_node_sets=("s1", "s2", "s3", "s4"),
                      measurement_node_set="acc", fixed_node_set="feet"),
        jg.MatrixCasing(K_path="K.mtx", M_path="M.mtx",
                        node_names=("bearing1", "bearing2", "bearing3", "bearing4", "acc"),
                        node_kinds=("bearing",) * 4 + ("measurement",),
                        node_positions=tuple(0.001 * i for i in range(15))),
    ],
    ids=lambda c: c.type_name,
)
def test_every_casing_type_round_trips(casing, tmp_path):
    case = dataclasses.replace(jg.cases.centrifuge_rig(), casing=casing)
    p = tmp_path / "c.toml"
    save_case(case, p)
    assert load_case(p) == case
    assert f'[casing]\ntype = "{casing.type_name}"\n' in p.read_text()
