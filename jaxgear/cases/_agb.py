"""Case A: the accessory-gearbox stage of the reference study (docs/reference-cases.md).

Given by the study: the helical pair (m_n 4.25 mm, α_n 25°, z 23/57, β 15°, b 70 mm, x 0),
gear-shaft masses 5.6 kg (driving) and 28.7 kg (driven), 1500 r/min and 300 kW input, four
bearings, a flexible casing. Everything else is chosen here, once, with the reason beside it.
Nothing is tuned to reproduce a published curve.

Layout (body frame, m): the casing spans z = 0 … 0.16 with 12 mm end walls whose mid-planes
(z = 0.006 and z = 0.154) carry the bearing seats; the driving shaft's input spline sticks out
of the front wall (z < 0), the driven shaft's output end out of the back wall (z > 0.16); the
gears sit mid-casing at z = 0.08.

Bearings: `agb` carries catalogue rolling-element bearings sized to the journals (one reason
each in `_rolling_bearings`); `agb_linear` the same stage on constant 6x6 springs
(`_linear_bearings`), for comparison and for the results recorded with linear bearings.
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
    RollerBearing,
    Settings,
    Shaft,
    ShaftSegment,
)

MM = 1e-3

STEEL = Material("steel AISI 9310 (carburising aerospace gear steel)", 206e9, 0.3, 7850.0)
ALUMINIUM = Material("aluminium A357-T6 (cast gearbox housings)", 71e9, 0.33, 2680.0)

GEAR = {
    "module_n": 4.25 * MM,
    "pressure_angle_n": math.radians(25.0),
    "helix_angle": math.radians(15.0),
    "teeth1": 23,
    "teeth2": 57,
    "face_width1": 70 * MM,
    "face_width2": 70 * MM,
}


def annulus_disk(name, z, mass, r_out, r_in, width):
    """A gear body of the given mass with the inertias of a uniform annulus r_in…r_out."""
    Ip = 0.5 * mass * (r_out**2 + r_in**2)
    Id = mass * (3.0 * (r_out**2 + r_in**2) + width**2) / 12.0
    return Disk(name, z, mass, Id, Ip)


def _segments_mass(segments, rho):
    return sum(
        rho * math.pi / 4.0 * (s.d_outer**2 - s.d_inner**2) * s.length for s in segments
    )


def _linear_bearings() -> tuple[Bearing, ...]:
    """The linear bearings of `agb_linear`."""
    # Springs standing for rolling-element bearings of order 5e8 N/m radially
    # (docs/reference-cases.md gives 1e8–1e9), axial 2e8 N/m, tilting 5e4 N·m/rad (deep-groove ball bearings), θz free.
    # Damping 2e3 N·s/m radial (order of rolling-bearing damping with oil film).
    def brg(name, shaft, node, k_r=5e8):
        return Bearing(name, shaft, node, name, k_radial=k_r, k_axial=2e8, k_tilt=5e4,
                       c_radial=2e3, c_axial=1e3, c_tilt=1.0)

    return (
        brg("bearing1", "driving", "bearing1"),
        brg("bearing2", "driving", "bearing2"),
        brg("bearing3", "driven", "bearing3"),
        brg("bearing4", "driven", "bearing4"),
    )


def _rolling_bearings() -> tuple[BallBearing | RollerBearing, ...]:
    """The catalogue rolling-element bearings of `agb`, one reason each. Clearances are
    operating clearances: the ISO 5753-1 Group N (CN) unmounted range reduced by the
    interference fits, taken as about half the CN mid value (an estimate; the clearance is a
    design variable of the bearing studies)."""
    return (
        # 40 mm journal, casing bore radius 40 mm: a 6208 (OD 80 mm) locates the driving
        # shaft at its input end and carries the helix's axial load (~10 kN)
        BallBearing(name="bearing1", shaft="driving", shaft_node="bearing1",
                    casing_node="bearing1", designation="6208", clearance=10e-6),
        # the other driving journal floats axially: NU208 (same OD, 1.9x the 6208's C)
        RollerBearing(name="bearing2", shaft="driving", shaft_node="bearing2",
                      casing_node="bearing2", designation="NU208", clearance=20e-6),
        # 50 mm journal, bore radius 45 mm: an NU210 floats the driven shaft at its free end
        RollerBearing(name="bearing3", shaft="driven", shaft_node="bearing3",
                      casing_node="bearing3", designation="NU210", clearance=20e-6),
        # a 6210 (OD 90 mm) locates the driven shaft at its output end
        BallBearing(name="bearing4", shaft="driven", shaft_node="bearing4",
                    casing_node="bearing4", designation="6210", clearance=10e-6),
    )


def _stage(bearings, name: str, note: str) -> Case:
    """The stage with the given bearings (everything else is the same in both cases)."""
    rho = STEEL.rho
    # Pitch radii from ISO 21771 (docs/gear-mesh.md): r1 = 50.599 mm, r2 = 125.398 mm.
    r1 = 23 * 4.25 * MM / math.cos(math.radians(15.0)) / 2.0
    r2 = 57 * 4.25 * MM / math.cos(math.radians(15.0)) / 2.0

    # Driving gear shaft: hollow 40/20 mm journals (6208-size bearings, 80 mm OD), a solid
    # 30 mm input spline; total length 230 mm, shaft start at body z = -0.06.
    seg1 = (
        ShaftSegment(50 * MM, 30 * MM, 0.0),  # input spline / coupling seat
        ShaftSegment(180 * MM, 40 * MM, 20 * MM),  # journals and the pinion core
    )
    m_shaft1 = _segments_mass(seg1, rho)
    # The pinion is integral with the shaft: its body (teeth + rim outside the 40 mm core) is a
    # rigid disk whose mass closes the study's 5.6 kg gear-shaft mass; inertias of an annulus
    # from the core radius to the pitch radius.
    pinion = annulus_disk("pinion", 140 * MM, 5.6 - m_shaft1, r1, 20 * MM, 70 * MM)
    driving = Shaft(
        name="driving",
        segments=seg1,
        nodes=(
            Node("input", "power_input", 20 * MM),  # coupling centre on the spline
            Node("bearing1", "bearing", 66 * MM),  # input-end bearing (front wall z = 0.006)
            Node("feature1", "geometric_feature", 103 * MM),
            Node("gear", "gear_mesh", 140 * MM),  # pinion mid-face (body z = 0.08)
            Node("feature2", "geometric_feature", 177 * MM),
            Node("bearing2", "bearing", 214 * MM),  # non-input-end bearing (z = 0.154)
        ),
        disks=(pinion,),
        material=STEEL,
        z_start=-60 * MM,
        element_length=5 * MM,
    )

    # Driven gear shaft: hollow 50/30 mm (6210-size bearings, 90 mm OD), 240 mm long from
    # body z = -0.01; output spline 45/25 mm behind the back wall.
    seg2 = (
        ShaftSegment(190 * MM, 50 * MM, 30 * MM),
        ShaftSegment(50 * MM, 45 * MM, 25 * MM),
    )
    m_shaft2 = _segments_mass(seg2, rho)
    # Wheel body: a rigid disk whose mass closes the study's 28.7 kg; annulus inertias from
    # the 25 mm shaft radius to the pitch radius (a solid wheel: 57 teeth, 70 mm face).
    wheel = annulus_disk("wheel", 90 * MM, 28.7 - m_shaft2, r2, 25 * MM, 70 * MM)
    driven = Shaft(
        name="driven",
        segments=seg2,
        nodes=(
            Node("bearing3", "bearing", 16 * MM),  # non-output-end bearing (z = 0.006)
            Node("feature3", "geometric_feature", 53 * MM),
            Node("gear", "gear_mesh", 90 * MM),  # wheel mid-face (z = 0.08)
            Node("feature4", "geometric_feature", 127 * MM),
            Node("bearing4", "bearing", 164 * MM),  # output-end bearing (z = 0.154)
            Node("output", "power_output", 220 * MM),  # output coupling centre
        ),
        disks=(wheel,),
        material=STEEL,
        z_start=-10 * MM,
        element_length=5 * MM,
    )

    gears = GearPair(
        **GEAR,
        material=STEEL,
        # Normal backlash: the ISO/TR 10064-2 minimum j_bn,min = (2/3)(0.06 + 0.0005 a + 0.03 m_n)
        # mm = 0.184 mm at a = 176 mm, m_n = 4.25 mm, rounded to 0.18 mm (full gap; the model
        # uses the half gap b0 = 90 µm).
        backlash=180e-6,
        # Static TE and runout from an ISO 1328 accuracy grade 5 (ground aerospace accessory
        # gears), tolerances at grade 5 (×√2 per grade; d1 = 101.2 mm, d2 = 250.8 mm, m_n 4.25):
        #   profile form  f_fα = 2.5√m_n + 0.17√d + 0.5 = 7.36 / 8.35 µm  (ISO 1328-1:1995)
        #   total pitch   F_p  = 0.3 m_n + 1.25√d + 7    = 20.9 / 28.1 µm  (ISO 1328-1:1995)
        #   radial runout F_r  = 0.8 F_p                 = 16.7 / 22.5 µm  (ISO 1328-2:1997)
        # TE at the mesh harmonics: the form deviation repeats on every tooth; its f_m amplitude
        # is taken as half the pinion's f_fα (peak-to-peak f_fα), the 2 f_m one a third of that.
        te_amplitudes=(3.68e-6, 1.23e-6),
        te_phases=(0.0, 0.0),
        # Once-per-rev runout: the field is the TE amplitude on the flank normal, e = E cos β_b
        # for a centre eccentricity E = F_r/2 (F_r is the total indicator reading of the radial
        # runout): 8.34 µm × cos 13.566° = 8.11 µm and 11.23 µm × 0.9721 = 10.92 µm.
        runout1=8.11e-6,
        runout2=10.92e-6,
        damping_ratio=0.05,  # 0.03–0.1 is the range used in gear-dynamics literature
        # Tooth entry/exit smoothing 0.6 mm along the LoA (≈ 5 % of p_bt = 12.45 mm): the
        # width over which a real pair takes up load (tip relief, elastic approach); with 24
        # slices (0.7 mm apart along the LoA) the sliced sum is converged (tests/benchmarks).
        contact_smoothing=0.6e-3,
        n_slices=24,
    )

    # Casing: cast aluminium box enclosing both gears with ~15 mm clearance:
    # x from -0.075 to 0.325 (wheel tip at 0.306), y ±0.15 (wheel tip 0.130), z 0…0.16.
    casing = BoxCasing(
        center=(0.125, 0.0, 0.08),
        size=(0.40, 0.30, 0.16),
        wall=8 * MM,
        end_wall=12 * MM,
        bore_radii=(40 * MM, 40 * MM, 45 * MM, 45 * MM),  # 6208 / 6210 outer radii
        measurement_point=(0.0, 0.06, 0.0),  # on the front wall, above the input bearing
        foot_size=40 * MM,
        material=ALUMINIUM,
        mesh_size=20 * MM,
    )

    operating = Operating(
        speed=1500.0 * 2.0 * math.pi / 60.0,
        power=300e3,
        # Driven accessory on a quill shaft: 5e5 N·m/rad puts the load mode near 200 Hz,
        # well below f_m = 575 Hz (a stiff accessory drive).
        load_stiffness=5e5,
        load_damping_ratio=0.1,
    )
    settings = Settings(duration=0.05, transient=0.02, sample_rate=25600.0)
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


def agb() -> Case:
    """The accessory-gearbox stage (docs/reference-cases.md) on catalogue rolling-element
    bearings sized to its 40 mm (driving) and 50 mm (driven) journals: 6208 + NU208, NU210 +
    6210 (docs/bearings.md). The built-in case and the command line's default."""
    return _stage(_rolling_bearings(), "agb",
                  "Rolling bearings: 6208 + NU208 (driving), NU210 + 6210 (driven), "
                  "docs/bearings.md.")


def agb_linear() -> Case:
    """The same stage on linear bearings (constant 6x6 springs of aerospace order), kept for
    comparison with `agb` and for the results recorded with linear bearings."""
    return _stage(_linear_bearings(), "agb_linear",
                  "Linear bearings (constant 6x6 springs), for comparison with agb.")
