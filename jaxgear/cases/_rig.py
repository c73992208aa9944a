"""Case B: the centrifuge test rig of the reference study (docs/reference-cases.md).

Given by the study: a spur pair m 2 mm, α 20°, z 17/42, face widths 12 / 10 mm, input
1500 r/min, load torque 1.85 N·m (at the driven shaft), on a 7.8 m centrifuge arm at
33.8 / 47.9 / 58.6 r/min, accelerometer (x) on the input-end bearing housing sampled at
10 240 Hz. Rig dimensions are not given: the choices below are those of a small laboratory
gearbox with 20 mm shafts in 6204 ball bearings, each with its reason.

Bearings: `centrifuge_rig` carries four catalogue 6204 ball bearings (`_rolling_bearings`);
`centrifuge_rig_linear` the same rig on constant 6x6 springs (`_linear_bearings`), for
comparison and for the results recorded with linear bearings.
"""

from __future__ import annotations

import math

from ..case import (
    BallBearing,
    Bearing,
    BoxCasing,
    Case,
    Disk,
    GearPair,
    Material,
    Node,
    Operating,
    Settings,
    Shaft,
    ShaftSegment,
)

MM = 1e-3
STEEL = Material("steel 42CrMo4 (test gears)", 206e9, 0.3, 7850.0)
HOUSING = Material("steel S355 (welded rig housing)", 206e9, 0.3, 7850.0)

LOAD_TORQUE = 1.85  # N·m at the driven shaft (docs/reference-cases.md)
SPEED_RPM = 1500.0
Z1, Z2 = 17, 42


def _disk(name, z, r_out, r_in, width, rho=7850.0):
    m = rho * math.pi * (r_out**2 - r_in**2) * width
    return Disk(name, z, m, m * (3 * (r_out**2 + r_in**2) + width**2) / 12.0,
                0.5 * m * (r_out**2 + r_in**2))


def _linear_bearings() -> tuple[Bearing, ...]:
    """The linear bearings of `centrifuge_rig_linear`."""
    # springs standing for 6204 deep-groove ball bearings, lightly loaded: 1.5e8 N/m radial,
    # 5e7 axial
    def brg(name, shaft, node):
        return Bearing(name, shaft, node, name, k_radial=1.5e8, k_axial=5e7, k_tilt=1e4,
                       c_radial=500.0, c_axial=300.0, c_tilt=0.2)

    return (
        brg("bearing1", "driving", "bearing1"),
        brg("bearing2", "driving", "bearing2"),
        brg("bearing3", "driven", "bearing3"),
        brg("bearing4", "driven", "bearing4"),
    )


def _rolling_bearings() -> tuple[BallBearing, ...]:
    """The catalogue bearings of `centrifuge_rig`, with the reason."""
    # 20 mm journals in 6204 seats (bore radius 23.5 mm): 6204 deep-groove ball bearings; all
    # four locate (a spur pair: no axial mesh load); operating clearance ~6 µm (about half the
    # ISO 5753-1 CN mid value, the interference fits taking the rest, as for the AGB)
    return tuple(BallBearing(name=f"bearing{i}", shaft="driving" if i <= 2 else "driven",
                             shaft_node=f"bearing{i}", casing_node=f"bearing{i}",
                             designation="6204", clearance=6e-6) for i in range(1, 5))


def _rig(bearings, name: str, note: str) -> Case:
    """The rig with the given bearings (everything else is the same in both cases)."""
    # Solid 20 mm shafts, 140 mm long; gear bodies as steel disks from the 10 mm shaft radius
    # to the pitch radius (17 mm and 42 mm), their own face widths.
    driving = Shaft(
        name="driving",
        segments=(ShaftSegment(140 * MM, 20 * MM, 0.0),),
        nodes=(
            Node("input", "power_input", 10 * MM),  # motor coupling
            Node("bearing1", "bearing", 45 * MM),  # input-end bearing (front wall, z = 0.005)
            Node("gear", "gear_mesh", 70 * MM),
            Node("bearing2", "bearing", 95 * MM),  # back wall, z = 0.055
            Node("feature1", "geometric_feature", 125 * MM),
        ),
        disks=(_disk("pinion", 70 * MM, 17 * MM, 10 * MM, 12 * MM),),
        material=STEEL,
        z_start=-40 * MM,
        element_length=5 * MM,
    )
    driven = Shaft(
        name="driven",
        segments=(ShaftSegment(140 * MM, 20 * MM, 0.0),),
        nodes=(
            Node("feature2", "geometric_feature", 15 * MM),
            Node("bearing3", "bearing", 45 * MM),
            Node("gear", "gear_mesh", 70 * MM),
            Node("bearing4", "bearing", 95 * MM),
            Node("output", "power_output", 130 * MM),  # brake / load coupling
        ),
        disks=(_disk("wheel", 70 * MM, 42 * MM, 10 * MM, 10 * MM),),
        material=STEEL,
        z_start=-40 * MM,
        element_length=5 * MM,
    )
    gears = GearPair(
        module_n=2 * MM,
        pressure_angle_n=math.radians(20.0),
        helix_angle=0.0,
        teeth1=Z1,
        teeth2=Z2,
        face_width1=12 * MM,
        face_width2=10 * MM,
        material=STEEL,
        # Normal backlash: the ISO/TR 10064-2 minimum j_bn,min = (2/3)(0.06 + 0.0005 a + 0.03 m)
        # mm = 0.0997 mm at a = 59 mm, m = 2 mm (full gap).
        backlash=100e-6,
        # ISO 1328 accuracy grade 6 (ground test gears), tolerances at grade 5 × √2
        # (d1 = 34 mm, d2 = 84 mm, m 2 mm):
        #   profile form  f_fα = (2.5√m + 0.17√d + 0.5)·√2 = 7.11 / 7.91 µm (ISO 1328-1:1995)
        #   total pitch   F_p = (0.3 m + 1.25√d + 7)·√2     = 21.1 / 27.0 µm (ISO 1328-1:1995)
        #   radial runout F_r = 0.8 F_p                     = 16.8 / 21.6 µm (ISO 1328-2:1997)
        # TE f_m amplitude half the pinion's f_fα, the 2 f_m one a third of that (as case A).
        te_amplitudes=(3.56e-6, 1.19e-6),
        te_phases=(0.0, 0.0),
        # runout: the TE amplitude on the flank normal, e = E cos β_b with the eccentricity
        # E = F_r/2; spur (cos β_b = 1): 16.8/2 = 8.40 µm and 21.6/2 = 10.80 µm
        runout1=8.40e-6,
        runout2=10.80e-6,
        damping_ratio=0.05,
        contact_smoothing=0.3e-3,  # ≈ 5 % of p_bt = 5.90 mm, as for the AGB pair
        n_slices=1,  # spur: every slice would be identical
    )

    a = (Z1 + Z2) * 2 * MM / 2.0  # 59 mm
    casing = BoxCasing(
        center=(a / 2.0, 0.0, 0.03),
        size=(0.20, 0.16, 0.06),
        wall=10 * MM,
        end_wall=10 * MM,  # bearing walls at z = 0 … 0.01 and 0.05 … 0.06 (mid 0.005, 0.055)
        bore_radii=(23.5 * MM,) * 4,  # 6204 outer radius
        measurement_point=(0.0, 0.04, 0.0),  # accelerometer on the input-end housing
        foot_size=30 * MM,
        material=HOUSING,
        mesh_size=15 * MM,
    )
    omega = SPEED_RPM * 2 * math.pi / 60.0
    power = LOAD_TORQUE * Z1 / Z2 * omega  # ≈ 118 W: input torque from the load torque
    operating = Operating(speed=omega, power=power, load_stiffness=300.0, load_damping_ratio=0.2)
    # (a soft brake coupling: the load mode near 140 Hz, well below f_m = 425 Hz)
    # rtol 1e-5 (tighter than the default 1e-4): the rig's casing acceleration is ~1e-2 m/s²,
    # three orders below the AGB's, and at rtol 1e-4 the solver's error shows up as spurious
    # low-frequency lines in its spectrum (measured; tests/test_experiments.py)
    settings = Settings(duration=0.08, transient=0.04, sample_rate=10240.0, rtol=1e-5, atol=1e-7)
    return Case(
        name=name,
        description=f"{__doc__.strip().splitlines()[0]} {note}",
        driving_shaft=driving,
        driven_shaft=driven,
        gear_pair=gears,
        bearings=bearings,
        casing=casing,
        operating=operating,
        settings=settings,
    )


def centrifuge_rig() -> Case:
    """The centrifuge test rig (docs/reference-cases.md) on four 6204 deep-groove ball
    bearings (docs/bearings.md)."""
    return _rig(_rolling_bearings(), "centrifuge_rig",
                "Rolling bearings: four 6204 deep-groove ball bearings, docs/bearings.md.")


def centrifuge_rig_linear() -> Case:
    """The same rig on linear bearings (constant 6x6 springs standing for the 6204s), kept
    for comparison with `centrifuge_rig` and for the results recorded with linear bearings."""
    return _rig(_linear_bearings(), "centrifuge_rig_linear",
                "Linear bearings (constant 6x6 springs), for comparison with centrifuge_rig.")
