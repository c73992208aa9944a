"""The built-in three-shaft accessory train: input → idler → output pad (docs/gear-trains.md).

Built on the accessory-gearbox stage (`agb`, docs/reference-cases.md): its input shaft and
pinion, its helical gear form (m_n 4.25 mm, α_n 25°, β 15°, b 70 mm, x 0), its operating point
and its bearing rates. An idler between the input and the output pad bends the train by 40°
(accessory gearboxes follow the engine casing in a curve) and reverses nothing at the pad
(input and pad turn the same way; the pad's speed is the AGB's driven speed, 1500 × 23/57 =
605 r/min, a slow pad such as a hydraulic-pump drive). Everything else is chosen here, once,
with the reason beside it. Linear bearings (constant 6×6 springs, as `agb_linear`), on rigid
ground: the train's case has no casing, so that its overload sweep and benchmark measure the
train itself (a flexible casing with one bore per bearing works for trains too).

`accessory_train_rolling` is the same train on catalogue rolling-element bearings sized to the
journals (one reason each in `_rolling_bearings`), also on rigid ground.
"""

from __future__ import annotations

import dataclasses
import math

from ..case import BallBearing, Node, RigidCasing, RollerBearing, Shaft
from ..train import Gear, Output, Train, TrainMesh, TrainShaft
from ._agb import MM, STEEL, agb_linear, annulus_disk

__all__ = ["accessory_train", "accessory_train_rolling"]


def _train_shaft(s: Shaft, name: str, gear: str, **kw) -> TrainShaft:
    fields = {f.name: getattr(s, f.name) for f in dataclasses.fields(Shaft)}
    fields.update(name=name, **kw)
    return TrainShaft(**fields, gears=(Gear(gear, "gear"),))


def accessory_train() -> Train:
    """Input (the AGB pinion shaft, 23 teeth) → idler (41 teeth) → output pad (57 teeth), on
    the AGB's linear bearings."""
    return _accessory(None, "accessory_train", "")


def _rolling_bearings():
    """The catalogue rolling-element bearings of `accessory_train_rolling`, one reason each.
    Operating clearances as in `agb` (about half the ISO 5753-1 Group N mid value: 10 µm
    ball, 20 µm roller)."""
    def ball(name, shaft, node, d):
        return BallBearing(name=name, shaft=shaft, shaft_node=node, casing_node=name,
                           designation=d, clearance=10e-6)

    def roller(name, shaft, node, d):
        return RollerBearing(name=name, shaft=shaft, shaft_node=node, casing_node=name,
                             designation=d, clearance=20e-6)

    return (
        # the input is the AGB's driving shaft with the same pinion and mesh load: the AGB's
        # 6208 (40 mm journal) locates it and takes the helix's axial load at the input end
        ball("input_front", "input", "bearing1", "6208"),
        # and its NU208 floats the other end (same OD, 1.9x the 6208's C)
        roller("input_rear", "input", "bearing2", "NU208"),
        # the idler carries the vector sum of its two mesh forces (1.45x one mesh's at this
        # bend, ~31 kN per journal) and no net axial load (its two helix forces cancel): the
        # NU210, the largest C on a 50 mm journal in the catalogue, at the free end
        roller("idler_front", "idler", "bearing3", "NU210"),
        # and a 63-series ball on the same 50 mm journal to locate it axially (C 65 kN, 1.75x
        # the 6210's), the axial location taking only the small net thrust
        ball("idler_rear", "idler", "bearing4", "6310"),
        # the pad is the AGB's driven shaft with the same mesh load: its NU210 floats the
        # free end ...
        roller("pad_front", "pad", "bearing3", "NU210"),
        # ... and its 6210 (50 mm journal) locates the output end and takes the helix's thrust
        ball("pad_rear", "pad", "bearing4", "6210"),
    )


def accessory_train_rolling() -> Train:
    """`accessory_train` on catalogue rolling-element bearings sized to its journals: 6208 +
    NU208 (input), NU210 + 6310 (idler), NU210 + 6210 (pad); docs/gear-trains.md."""
    return _accessory(_rolling_bearings(), "accessory_train_rolling",
                      " Rolling bearings: 6208 + NU208 (input), NU210 + 6310 (idler), "
                      "NU210 + 6210 (pad).")


def _accessory(rolling, name: str, note: str) -> Train:
    """The accessory train on the AGB's linear bearings (`rolling` None) or on `rolling`."""
    case = agb_linear()
    gp = case.gear_pair
    cos_b = math.cos(gp.helix_angle)
    # Idler: 41 teeth, between the 23-tooth input and the 57-tooth pad, so that the centre
    # distances (140.8 and 215.6 mm) leave room for the input's and the pad's bearings; 41 is
    # prime against 23 and 57 (hunting teeth: every tooth meets every tooth of its mates).
    z_idler = 41
    r_idler = z_idler * gp.module_n / cos_b / 2.0  # pitch radius 90.2 mm
    # The idler shaft is the AGB's driven shaft (50/30 mm hollow, 6210-size bearings) without
    # a load: its spline end is a plain feature node; its gear a solid 70 mm wide annulus from
    # the 25 mm shaft radius to the pitch radius (the AGB wheel's body rule): 13.0 kg.
    dr = case.driven_shaft
    m_body = STEEL.rho * math.pi * (r_idler**2 - (25 * MM) ** 2) * 70 * MM
    idler_disk = annulus_disk("idler_gear", 90 * MM, m_body, r_idler, 25 * MM, 70 * MM)
    idler_nodes = tuple(Node(n.name, "geometric_feature", n.z) if n.kind == "power_output" else n
                        for n in dr.nodes)
    shafts = (
        _train_shaft(case.driving_shaft, "input", "g_input"),
        _train_shaft(dr, "idler", "g_idler", nodes=idler_nodes, disks=(idler_disk,)),
        # the pad: the AGB's driven shaft and wheel (57 teeth, 28.7 kg gear shaft) unchanged
        _train_shaft(dr, "pad", "g_pad"),
    )

    def backlash(z1, z2):
        # ISO/TR 10064-2 minimum j_bn,min = (2/3)(0.06 + 0.0005 a + 0.03 m_n) mm, as in the AGB
        a_mm = 0.5 * (z1 + z2) * gp.module_n / cos_b / MM
        return round((2.0 / 3.0) * (0.06 + 0.0005 * a_mm + 0.03 * gp.module_n / MM), 2) * MM

    # The AGB's tooth form, accuracy grade (TE, runout), damping and slicing for both meshes:
    # one gear family, one grade of finish. Helix signed with gear a's hand: the input is
    # right-handed, so the idler is left-handed (mesh 2: −15°) and the pad right-handed.
    m1 = dataclasses.replace(gp, teeth1=23, teeth2=z_idler, backlash=backlash(23, z_idler),
                             position_angle=0.0)  # the idler on +x of the input
    m2 = dataclasses.replace(gp, teeth1=z_idler, teeth2=57, backlash=backlash(z_idler, 57),
                             helix_angle=-gp.helix_angle,
                             # the pad 40° above the line input–idler: the train curves
                             position_angle=math.radians(40.0))
    meshes = (TrainMesh("input_idler", "g_input", "g_idler", m1),
              TrainMesh("idler_pad", "g_idler", "g_pad", m2))

    def brg(b, shaft, name):
        # the AGB's linear bearing rates (5e8 N/m radial; 6208 / 6210 sizes), on rigid ground
        return dataclasses.replace(b, name=name, shaft=shaft, casing_node=name)

    b = case.bearings
    bearings = (brg(b[0], "input", "input_front"), brg(b[1], "input", "input_rear"),
                brg(b[2], "idler", "idler_front"), brg(b[3], "idler", "idler_rear"),
                brg(b[2], "pad", "pad_front"), brg(b[3], "pad", "pad_rear"))
    if rolling is not None:  # the same names, shafts, nodes and (rigid-ground) seats
        assert [(r.name, r.shaft, r.shaft_node) for r in rolling] == [
            (x.name, x.shaft, x.shaft_node) for x in bearings]
        bearings = rolling
    return Train(
        name=name,
        description=__doc__.strip().splitlines()[0] + note,
        shafts=shafts,
        meshes=meshes,
        bearings=bearings,
        casing=RigidCasing(),
        # the AGB's operating point (1500 r/min, 300 kW) and its pad coupling (5e5 N·m/rad)
        operating=case.operating,
        input_shaft="input",
        outputs=(Output("pad", "pad"),),
        settings=case.settings,
    )
