"""The built-in cases with rolling-element bearings (docs/bearings.md, docs/reference-cases.md).

The same gearboxes as `agb` and `centrifuge_rig` (which keep their linear bearings, for
comparison and for the recorded results), with catalogue bearings sized to the journals.
Clearances are operating clearances: the ISO 5753-1 Group N (CN) unmounted range reduced by
the interference fits, taken as about half the CN mid value (an estimate; the clearance is a
design variable of the bearing studies).
"""

from __future__ import annotations

import dataclasses

from ..case import BallBearing, Case, RollerBearing
from ._agb import agb
from ._rig import centrifuge_rig


def _swap(case: Case, specs: dict[str, tuple[type, dict]], name: str, note: str) -> Case:
    bs = []
    for b in case.bearings:
        cls, kw = specs[b.name]
        bs.append(cls(name=b.name, shaft=b.shaft, shaft_node=b.shaft_node,
                      casing_node=b.casing_node, **kw))
    return dataclasses.replace(case, name=name, bearings=tuple(bs),
                               description=f"{case.description} {note}")


def agb_rolling() -> Case:
    """The AGB stage with catalogue bearings on its 40 mm (driving) and 50 mm (driven) journals."""
    specs = {
        # 40 mm journal, casing bore radius 40 mm: a 6208 (OD 80 mm) locates the driving shaft
        # at its input end and carries the helix's axial load (~10 kN)
        "bearing1": (BallBearing, {"designation": "6208", "clearance": 10e-6}),
        # the other driving journal floats axially: NU208 (same OD, 1.9x the 6208's C)
        "bearing2": (RollerBearing, {"designation": "NU208", "clearance": 20e-6}),
        # 50 mm journal, bore radius 45 mm: NU210 floats the driven shaft at its free end
        "bearing3": (RollerBearing, {"designation": "NU210", "clearance": 20e-6}),
        # a 6210 (OD 90 mm) locates the driven shaft at its output end
        "bearing4": (BallBearing, {"designation": "6210", "clearance": 10e-6}),
    }
    return _swap(agb(), specs, "agb_rolling",
                 "Rolling bearings: 6208 + NU208 (driving), NU210 + 6210 (driven), "
                 "docs/bearings.md.")


def centrifuge_rig_rolling() -> Case:
    """The centrifuge rig with 6204 deep-groove ball bearings on its 20 mm journals."""
    # 20 mm journals: the rig's linear bearings already stand for 6204s; all four locate
    # (a spur pair: no axial mesh load), CN operating clearance ~6 µm
    spec = (BallBearing, {"designation": "6204", "clearance": 6e-6})
    specs = {f"bearing{i}": spec for i in range(1, 5)}
    return _swap(centrifuge_rig(), specs, "centrifuge_rig_rolling",
                 "Rolling bearings: four 6204 deep-groove ball bearings, docs/bearings.md.")
