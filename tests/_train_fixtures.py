"""Small gear trains built from the accessory-gearbox case's parts (tests of jaxgear.train).

Rigid ground and the ISO 6336 (constant) mesh stiffness keep the builds fast; the hand checks
do not depend on the stiffness model.
"""

import dataclasses
import math

import jaxgear as jg
from jaxgear.case import Node, Shaft
from jaxgear.train import Gear, Output, Train, TrainMesh, TrainShaft


def shaft(s: Shaft, name: str, gears, *, extra_gear_node: str | None = None, position=()):
    """`s` as a train shaft called `name` with `gears` ((gear name, node) pairs); the node
    `extra_gear_node` becomes a second gear-mesh node (a compound shaft)."""
    kw = {f.name: getattr(s, f.name) for f in dataclasses.fields(Shaft)}
    kw["name"] = name
    if extra_gear_node is not None:
        kw["nodes"] = tuple(Node(n.name, "gear_mesh", n.z) if n.name == extra_gear_node else n
                            for n in s.nodes)
    return TrainShaft(**kw, gears=tuple(Gear(g, n) for g, n in gears), position=position)


def pair(z1, z2, *, gamma_deg=0.0, helix_deg=0.0, model="iso6336"):
    gp = jg.cases.agb_linear().gear_pair
    return dataclasses.replace(gp, teeth1=z1, teeth2=z2, position_angle=math.radians(gamma_deg),
                               helix_angle=math.radians(helix_deg), stiffness_model=model,
                               te_amplitudes=(), te_phases=(), runout1=0.0, runout2=0.0)


def bearings(case, shaft_name, prefix, which=slice(2, None)):
    """The AGB's driven-shaft bearings (3, 4; `which`) on shaft `shaft_name`."""
    out = []
    for b in case.bearings[which]:
        out.append(dataclasses.replace(b, name=f"{prefix}_{b.name}", shaft=shaft_name,
                                       casing_node=f"{prefix}_{b.casing_node}"))
    return out


def idler_train(*, gammas=(0.0, 60.0), teeth=(23, 41, 57), **kw) -> Train:
    """Input (AGB driving shaft) → idler → output (both AGB driven shafts), rigid ground."""
    case = jg.cases.agb_linear()
    z1, zi, z3 = teeth
    shafts = (shaft(case.driving_shaft, "input", [("g_in", "gear")]),
              shaft(case.driven_shaft, "idler", [("g_idler", "gear")]),
              shaft(case.driven_shaft, "output", [("g_out", "gear")]))
    meshes = (TrainMesh("m1", "g_in", "g_idler", pair(z1, zi, gamma_deg=gammas[0])),
              TrainMesh("m2", "g_idler", "g_out", pair(zi, z3, gamma_deg=gammas[1])))
    args = {
        "name": "idler", "shafts": shafts, "meshes": meshes,
        "bearings": (*bearings(case, "input", "in", slice(0, 2)), *bearings(case, "idler", "i"),
                  *bearings(case, "output", "o")),
        "casing": jg.RigidCasing(), "operating": case.operating, "input_shaft": "input",
        "outputs": (Output("pad", "output"),)}
    args.update(kw)
    return Train(**args)


def two_stage_train(*, teeth=(23, 57, 25, 50), **kw) -> Train:
    """Input → compound intermediate shaft (two gears) → output: a two-stage reduction."""
    case = jg.cases.agb_linear()
    z1, z2, z3, z4 = teeth
    shafts = (shaft(case.driving_shaft, "input", [("g1", "gear")]),
              shaft(case.driven_shaft, "counter", [("g2", "gear"), ("g3", "feature4")],
                    extra_gear_node="feature4"),
              shaft(case.driven_shaft, "output", [("g4", "gear")]))
    meshes = (TrainMesh("stage1", "g1", "g2", pair(z1, z2)),
              TrainMesh("stage2", "g3", "g4", pair(z3, z4, gamma_deg=90.0)))
    args = {
        "name": "two_stage", "shafts": shafts, "meshes": meshes,
        "bearings": (*bearings(case, "input", "in", slice(0, 2)), *bearings(case, "counter", "c"),
                  *bearings(case, "output", "o")),
        "casing": jg.RigidCasing(), "operating": case.operating, "input_shaft": "input",
        "outputs": (Output("pad", "output"),)}
    args.update(kw)
    return Train(**args)


def rolling_idler_train(**kw) -> Train:
    """`idler_train` on the AGB's catalogue rolling-element bearings (`jg.cases.agb`): 6208 +
    NU208 on the input, NU210 + 6210 on the idler and on the output; rigid ground."""
    case = jg.cases.agb()
    args = {"bearings": (*bearings(case, "input", "in", slice(0, 2)),
                         *bearings(case, "idler", "i"), *bearings(case, "output", "o"))}
    args.update(kw)
    return idler_train(**args)


def idler_box_casing(mesh_size=0.04):
    """A coarse box casing (the AGB's, grown to hold `idler_train`'s three shafts at its default
    position angles 0 and 60 deg), one bore per bearing."""
    return dataclasses.replace(jg.cases.agb_linear().casing, center=(0.125, 0.06, 0.08),
                               size=(0.42, 0.38, 0.16),
                               bore_radii=(0.04, 0.04) + (0.045,) * 4, mesh_size=mesh_size)
