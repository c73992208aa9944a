r"""Gear trains: any number of shafts and meshes (docs/gear-trains.md).

A :class:`Train` describes a gearbox as a graph: shafts (each a stepped Timoshenko shaft with
its disks, nodes and named gears), meshes between gears on different shafts, the bearings
(any number per shaft, each naming its shaft), the casing, the power input and the loaded
outputs. :meth:`Train.from_case` reads a two-shaft :class:`jaxgear.Case` as a one-mesh train;
:func:`jaxgear.build_train` assembles the model (a :class:`jaxgear.Gearbox` with every shaft and mesh)
that `jaxgear.static_equilibrium` and `jaxgear.simulate` solve.

Everything is SI (m, kg, s, N, rad); a train *file* (TOML, :func:`jaxgear.load_train`, in :mod:`jaxgear.casefile`) writes the
unit as a key suffix, like a case file (docs/case-file.md). Validation happens at
construction and raises :class:`jaxgear.CaseError` with one line naming the field
(``Train.meshes[1].gear_b = 'idler': ...``; in a file ``meshes[1].gear_b = ...``).

**Layout.** Every shaft axis is parallel to body z. The input shaft sits at its `position`
(default the origin); every other shaft's axis position follows from the meshes: across the
mesh from gear *a* to gear *b*, the axis of *b*'s shaft lies at the operating centre distance
$a_w$ along $e_c = (\cos\gamma, \sin\gamma, 0)$, $\gamma$ the mesh's position angle
(`pair.position_angle`). A shaft that gives its own `position`, and a loop of meshes that comes
back to a shaft already placed, are checked against it (to `POSITION_TOL`).

**Speeds.** The input shaft turns at `operating.speed` about +z; across an external mesh the
speed ratio is $\Omega_b/\Omega_a = -z_a/z_b$; the gears of one (compound) shaft turn together.
"""

# ruff: noqa: RUF009

from __future__ import annotations

import dataclasses
import math
import re
from collections import deque
from dataclasses import dataclass

from ._fields import check_finite as _finite
from ._fields import check_nonneg as _nonneg
from ._fields import coerce_floats as _coerce_floats
from ._fields import raise_field_error as _err
from ._fields import unit_field as _f
from .case import (
    BearingSpec,
    Case,
    CaseError,
    CasingSpec,
    GearPair,
    Operating,
    Settings,
    Shaft,
)

__all__ = [
    "POSITION_TOL",
    "Gear",
    "Output",
    "Train",
    "TrainLayout",
    "TrainMesh",
    "TrainShaft",
    "operating_centre_distance",
]

#: tolerance of the layout checks (a given shaft position, a closed loop of meshes), m
POSITION_TOL = 1e-6

# mesh and bearing names become parts of output and parameter names (mesh_<name>_dte_rms,
# bearing_<name>_radial_mean, bearing_<name>.k_radial)
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_]*")
_NAME_RULE = ("must be letters, digits and underscores, starting with a letter or digit (it "
              "names outputs: mesh_<name>_..., bearing_<name>_...)")


@dataclass(frozen=True)
class Gear:
    """A gear on a shaft: its name (unique in the train) and the shaft's gear-mesh node it
    sits on (the bore centre in the face-width mid-plane, docs/gear-mesh.md)."""

    name: str = _f(doc="gear name, unique in the train")
    node: str = _f(doc="the shaft's condensation node (kind 'gear_mesh') the gear sits on")


@dataclass(frozen=True)
class TrainShaft(Shaft):
    """A shaft of a gear train: a :class:`jaxgear.case.Shaft` with its gears and, optionally,
    its axis position (docs/gear-trains.md#layout)."""

    gears: tuple[Gear, ...] = _f(doc="the gears on this shaft (two on a compound shaft)",
                                 default=())
    position: tuple[float, ...] = _f(
        "mm", "body-frame (x, y) of the shaft axis; [] = follows from the meshes", default=())

    def __post_init__(self):
        Shaft.__post_init__(self)
        if isinstance(self.gears, list):
            object.__setattr__(self, "gears", tuple(self.gears))
        if len(self.position) not in (0, 2):
            _err(self, "position", self.position, "needs 2 values (x, y) or none")
        _finite(self, "position")
        nodes = {n.name: n for n in self.nodes}
        for i, g in enumerate(self.gears):
            if g.node not in nodes:
                _err(self, f"gears[{i}].node", g.node,
                     f"no such node on shaft {self.name!r}; nodes are {list(nodes)}")
            if nodes[g.node].kind != "gear_mesh":
                _err(self, f"gears[{i}].node", g.node,
                     f"the node of a gear must be of kind 'gear_mesh', not {nodes[g.node].kind!r}")


@dataclass(frozen=True)
class TrainMesh:
    """An external gear mesh between gear `gear_a` (the driving one, on the input side) and
    gear `gear_b`, with its pair geometry: `pair.teeth1`, `pair.teeth2` are the teeth of
    gears a and b, `pair.position_angle` the angle of b's axis seen from a's, and the helix
    angle is signed with the hand of gear a (docs/conventions.md)."""

    name: str = _f(doc="mesh name (output names mesh_<name>_...)")
    gear_a: str = _f(doc="the driving gear")
    gear_b: str = _f(doc="the driven gear")
    pair: GearPair = _f(doc="geometry and mesh settings (gear 1 = a, gear 2 = b)")


@dataclass(frozen=True)
class Output:
    """A loaded output: the driven machine on the shaft's power output node.

    An output with a given `power` takes the torque $-P/\\Omega$ of its shaft; the one
    `reaction` output is the torsional load coupling of `operating` (docs/equations.md) and
    carries the rest of the input power (with one output, it is the reaction output).
    """

    name: str = _f(doc="label")
    shaft: str = _f(doc="the shaft it loads")
    node: str = _f(doc="its node on the shaft ('' = the shaft's power_output node)", default="")
    power: float = _f("kW", "power taken (not for the reaction output)", default=0.0)
    reaction: bool = _f(doc="the load coupling that takes the balance of the power",
                        default=False)

    def __post_init__(self):
        _coerce_floats(self)
        _nonneg(self, "power")
        if not isinstance(self.reaction, bool):
            _err(self, "reaction", self.reaction, "must be true or false")


def operating_centre_distance(gp: GearPair) -> float:
    r"""The operating centre distance of the pair, m (ISO 21771): `gp.center_distance` when
    given, else the zero-backlash working centre distance
    $a_w = a\cos\alpha_t/\cos\alpha_{wt}$, $\mathrm{inv}\,\alpha_{wt} = \mathrm{inv}\,\alpha_t
    + 2\tan\alpha_n (x_1 + x_2)/(z_1 + z_2)$ (the value `jaxgear.gear.geometry.gear_pair` uses)."""
    if gp.center_distance > 0:
        return gp.center_distance
    m_t = gp.module_n / math.cos(gp.helix_angle)
    alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
    a = 0.5 * m_t * (gp.teeth1 + gp.teeth2)
    xs = gp.profile_shift1 + gp.profile_shift2
    if xs == 0.0:
        return a
    inv = math.tan(alpha_t) - alpha_t + 2.0 * math.tan(gp.pressure_angle_n) * xs / (
        gp.teeth1 + gp.teeth2)
    x = alpha_t
    for _ in range(60):  # Newton on tan x − x = inv (monotone, from α_t)
        x = x - (math.tan(x) - x - inv) / math.tan(x) ** 2
    return a * math.cos(alpha_t) / math.cos(x)


@dataclass(frozen=True)
class TrainLayout:
    """What the topology gives (:meth:`Train.layout`): per shaft (train order) its speed ratio
    to the input (signed), axis position (x, y), m, and distance from the input in meshes; per
    mesh the indices of its two shafts."""

    ratios: tuple[float, ...]
    positions: tuple[tuple[float, float], ...]
    depth: tuple[int, ...]
    mesh_shafts: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Train:
    """A gear train: shafts, meshes, bearings, casing, input and outputs (docs/gear-trains.md).

    `operating.speed` is the input shaft's speed, `operating.power` the input power (the
    torque `P/Ω` about +z at the input shaft's power input node); `operating.load_stiffness`
    and `load_damping_ratio` are the reaction output's load coupling. The first mesh must
    have its gear a on the input shaft (the input stage: it carries the model's speed and
    mesh frequency, `Gearbox.speed`, `Gearbox.f_mesh`).
    """

    name: str = _f(doc="train name")
    shafts: tuple[TrainShaft, ...] = _f(doc="the shafts")
    meshes: tuple[TrainMesh, ...] = _f(doc="the gear meshes; the first one is the input stage")
    bearings: tuple[BearingSpec, ...] = _f(doc="bearings, any number per shaft (each names it)")
    casing: CasingSpec = _f(doc="casing")
    operating: Operating = _f(doc="input speed and power, the reaction output's coupling")
    input_shaft: str = _f(doc="the shaft of the power input")
    outputs: tuple[Output, ...] = _f(doc="the loaded outputs")
    settings: Settings = _f(doc="solver and output settings", default_factory=Settings)
    description: str = _f(doc="free text: where each parameter comes from", default="")
    mesh_phasing: bool = _f(doc="phase the meshes that share a gear from the geometry "
                                "(docs/gear-trains.md#mesh-phasing); false: every mesh at "
                                "phase 0 at t = 0", default=True)

    def __post_init__(self):
        for n in ("shafts", "meshes", "bearings", "outputs"):
            if isinstance(getattr(self, n), list):
                object.__setattr__(self, n, tuple(getattr(self, n)))
        names = [s.name for s in self.shafts]
        if len(self.shafts) < 2:
            _err(self, "shafts", names, "a gear train needs at least two shafts")
        if len(set(names)) != len(names):
            _err(self, "shafts", names, "shaft names must be unique")
        gears: dict[str, int] = {}
        for i, s in enumerate(self.shafts):
            for j, g in enumerate(s.gears):
                if g.name in gears:
                    _err(self, f"shafts[{i}].gears[{j}].name", g.name,
                         "gear names must be unique in the train")
                gears[g.name] = i
        if len(self.meshes) == 0:
            _err(self, "meshes", [], "a gear train needs at least one mesh")
        mnames = [m.name for m in self.meshes]
        if len(set(mnames)) != len(mnames):
            _err(self, "meshes", mnames, "mesh names must be unique")
        for k, m in enumerate(self.meshes):
            if not _NAME_RE.fullmatch(str(m.name)):
                _err(self, f"meshes[{k}].name", m.name, _NAME_RULE)
        teeth: dict[str, tuple[int, str]] = {}
        forms: dict[str, tuple[tuple[float, ...], str]] = {}
        for k, m in enumerate(self.meshes):
            for side, key in (("gear_a", "teeth1"), ("gear_b", "teeth2")):
                g = getattr(m, side)
                if g not in gears:
                    _err(self, f"meshes[{k}].{side}", g,
                         f"unknown gear; the gears are {sorted(gears)}")
                z = getattr(m.pair, key)
                if g in teeth and teeth[g][0] != z:
                    _err(self, f"meshes[{k}].pair.{key}", z,
                         f"gear {g!r} has {teeth[g][0]} teeth in {teeth[g][1]}")
                teeth.setdefault(g, (z, f"mesh {m.name!r}"))
                # one gear, one tooth form: the profile shift (and the rack) of a gear that
                # is in several meshes must agree (its mesh phasing depends on them)
                x = m.pair.profile_shift1 if side == "gear_a" else m.pair.profile_shift2
                hand = m.pair.helix_angle if side == "gear_a" else -m.pair.helix_angle
                form = (x, m.pair.module_n, m.pair.pressure_angle_n, hand)
                if g in forms and not all(math.isclose(u, v, rel_tol=1e-12, abs_tol=1e-15)
                                          for u, v in zip(forms[g][0], form)):
                    _err(self, f"meshes[{k}].pair", m.name,
                         f"gear {g!r} has another profile shift, module, pressure angle or "
                         f"helix (angle and hand) in {forms[g][1]}")
                forms.setdefault(g, (form, f"mesh {m.name!r}"))
            if gears[m.gear_a] == gears[m.gear_b]:
                _err(self, f"meshes[{k}].gear_b", m.gear_b,
                     f"is on the same shaft {names[gears[m.gear_a]]!r} as gear_a "
                     f"{m.gear_a!r}; a mesh joins gears on different shafts")
        if self.input_shaft not in names:
            _err(self, "input_shaft", self.input_shaft, f"unknown shaft; the shafts are {names}")
        i_in = names.index(self.input_shaft)
        if "power_input" not in [n.kind for n in self.shafts[i_in].nodes]:
            _err(self, "input_shaft", self.input_shaft,
                 "the input shaft has no condensation node of kind 'power_input'")
        if gears[self.meshes[0].gear_a] != i_in:
            _err(self, "meshes[0].gear_a", self.meshes[0].gear_a,
                 f"the first mesh is the input stage: its gear_a must be on the input shaft "
                 f"{self.input_shaft!r}")
        # bearings
        if len(self.bearings) == 0:
            _err(self, "bearings", [], "a train needs at least one bearing")
        bnames = [b.name for b in self.bearings]
        if len(set(bnames)) != len(bnames):
            _err(self, "bearings", bnames, "bearing names must be unique")
        for i, b in enumerate(self.bearings):
            if not _NAME_RE.fullmatch(str(b.name)):
                _err(self, f"bearings[{i}].name", b.name, _NAME_RULE)
        for i, b in enumerate(self.bearings):
            if b.shaft not in names:
                _err(self, f"bearings[{i}].shaft", b.shaft, f"unknown shaft; the shafts are {names}")
            shaft = self.shafts[names.index(b.shaft)]
            if b.shaft_node not in [n.name for n in shaft.nodes]:
                _err(self, f"bearings[{i}].shaft_node", b.shaft_node,
                     f"no such node on shaft {shaft.name!r}; nodes are "
                     f"{[n.name for n in shaft.nodes]}")
        for i, s in enumerate(self.shafts):
            if not any(b.shaft == s.name for b in self.bearings):
                _err(self, f"shafts[{i}].name", s.name,
                     "no bearing holds this shaft; every shaft needs at least one")
        try:
            self.casing.check_bearings(self.bearings)
        except CaseError as e:
            raise e.within(Train, "casing") from None
        # outputs
        if len(self.outputs) == 0:
            _err(self, "outputs", [], "a train needs at least one output")
        for i, o in enumerate(self.outputs):
            if o.shaft not in names:
                _err(self, f"outputs[{i}].shaft", o.shaft, f"unknown shaft; the shafts are {names}")
            shaft = self.shafts[names.index(o.shaft)]
            if o.node:
                if o.node not in [n.name for n in shaft.nodes]:
                    _err(self, f"outputs[{i}].node", o.node,
                         f"no such node on shaft {shaft.name!r}")
            elif "power_output" not in [n.kind for n in shaft.nodes]:
                _err(self, f"outputs[{i}].shaft", o.shaft,
                     "the shaft has no condensation node of kind 'power_output' (or give node)")
        n_reac = sum(o.reaction for o in self.outputs)
        if len(self.outputs) > 1 and n_reac != 1:
            _err(self, "outputs", [o.name for o in self.outputs],
                 f"exactly one output must be the reaction output (reaction = true), got {n_reac}")
        given = sum(o.power for o in self.outputs if o is not self.reaction_output)
        if given > self.operating.power * (1 + 1e-12):
            _err(self, "outputs", [o.name for o in self.outputs],
                 f"the outputs take {given / 1e3:.4g} kW, more than the input power "
                 f"{self.operating.power / 1e3:.4g} kW")
        self.layout()  # speeds, positions, loops (raises)

    # ------------------------------------------------------------------ topology
    @property
    def reaction_output(self) -> Output:
        """The output whose load coupling carries the balance of the power."""
        if len(self.outputs) == 1:
            return self.outputs[0]
        return next(o for o in self.outputs if o.reaction)

    def gear(self, name: str) -> tuple[int, Gear]:
        """The shaft index and the :class:`Gear` called `name`."""
        for i, s in enumerate(self.shafts):
            for g in s.gears:
                if g.name == name:
                    return i, g
        raise CaseError(f"Train: no gear {name!r}")

    def layout(self, centre_distances: tuple[float, ...] | None = None) -> TrainLayout:
        """Speed ratios, axis positions and the meshes' shafts (module docstring).

        **Arguments:**
        - `centre_distances`: the operating centre distance of each mesh, m (default
          :func:`operating_centre_distance`; the build passes the geometry's).

        **Raises:** :class:`CaseError` naming the field for a shaft that no mesh reaches, a
        given position that the meshes contradict, a loop of meshes that does not close (in
        position or in speed), or a mesh whose gear_a is not on its input side.
        """
        names = [s.name for s in self.shafts]
        if centre_distances is None:
            centre_distances = tuple(operating_centre_distance(m.pair) for m in self.meshes)
        ms = tuple((self.gear(m.gear_a)[0], self.gear(m.gear_b)[0]) for m in self.meshes)
        n = len(self.shafts)
        i_in = names.index(self.input_shaft)
        ratio: list[float | None] = [None] * n
        pos: list[tuple[float, float] | None] = [None] * n
        depth = [-1] * n
        p0 = self.shafts[i_in].position
        ratio[i_in], pos[i_in], depth[i_in] = 1.0, (tuple(p0) if p0 else (0.0, 0.0)), 0
        queue = deque([i_in])
        used = [False] * len(self.meshes)
        while queue:
            i = queue.popleft()
            for k, (a, b) in enumerate(ms):
                if used[k] or i not in (a, b):
                    continue
                used[k] = True
                m = self.meshes[k]
                za, zb = m.pair.teeth1, m.pair.teeth2
                g, aw = m.pair.position_angle, centre_distances[k]
                ec = (aw * math.cos(g), aw * math.sin(g))
                if i == a:
                    j, r_j = b, -ratio[a] * za / zb
                    p_j = (pos[a][0] + ec[0], pos[a][1] + ec[1])
                else:
                    j, r_j = a, -ratio[b] * zb / za
                    p_j = (pos[b][0] - ec[0], pos[b][1] - ec[1])
                if pos[j] is not None:  # a loop closes here
                    gap = math.hypot(p_j[0] - pos[j][0], p_j[1] - pos[j][1])
                    if gap > POSITION_TOL:
                        _err(self, f"meshes[{k}].pair.position_angle", g,
                             f"the loop of meshes does not close: mesh {m.name!r} puts shaft "
                             f"{names[j]!r} at ({p_j[0] * 1e3:.4f}, {p_j[1] * 1e3:.4f}) mm, "
                             f"{gap * 1e3:.4g} mm from where the other meshes put it; check the "
                             "centre distances and position angles")
                    if not math.isclose(r_j, ratio[j], rel_tol=1e-12):
                        _err(self, f"meshes[{k}].pair.teeth2", m.pair.teeth2,
                             f"the loop of meshes does not close in speed: shaft {names[j]!r} "
                             f"would turn at {r_j:.6g} and {ratio[j]:.6g} x the input (the train "
                             "locks)")
                    continue
                given = self.shafts[j].position
                if given and math.hypot(p_j[0] - given[0], p_j[1] - given[1]) > POSITION_TOL:
                    _err(self, f"shafts[{j}].position", tuple(given),
                         f"the meshes put the axis of shaft {names[j]!r} at "
                         f"({p_j[0] * 1e3:.4f}, {p_j[1] * 1e3:.4f}) mm (centre distance and "
                         f"position angle of mesh {m.name!r})")
                if i == b:
                    _err(self, f"meshes[{k}].gear_a", m.gear_a,
                         f"gear_a must be the driving gear, on the input side of the mesh "
                         f"(swap gear_a and gear_b of mesh {m.name!r})")
                ratio[j], pos[j], depth[j] = r_j, p_j, depth[i] + 1
                queue.append(j)
        for j in range(n):
            if ratio[j] is None:
                _err(self, f"shafts[{j}].name", names[j],
                     "no chain of meshes joins this shaft to the input shaft")
        return TrainLayout(ratios=tuple(ratio), positions=tuple(pos), depth=tuple(depth),
                           mesh_shafts=ms)

    def mesh_phases(self, centre_distances: tuple[float, ...] | None = None) -> tuple[float, ...]:
        r"""The mesh phase of every mesh at $t = 0$, mesh cycles in [0, 1)
        (docs/gear-trains.md#mesh-phasing).

        For gear $G$ ($z$ teeth, spin sense $\hat\omega = \pm 1$) in mesh $k$, with the line of
        centres towards its mate at the angle $\theta_k$ and the angular half-thickness of
        its teeth at the operating pitch circle
        $\psi_k/2 = (\pi/2 + 2x\tan\alpha_n)/z + \mathrm{inv}\,\alpha_t - \mathrm{inv}\,\alpha_{wt,k}$,
        the mesh phase is
        $\varphi_k = C_G + \tfrac{z}{2\pi}\big[-\hat\omega\theta_k + \sigma_k\psi_k/2\big]$
        (mod 1), $\sigma_k = +1$ where $G$ drives (its leading flank is loaded), $-1$ where it is
        driven (its trailing flank), and $C_G$ the gear's clocking. So the two meshes of one
        gear differ by
        $\varphi_2 - \varphi_1 = \tfrac{z}{2\pi}\big[\hat\omega(\theta_1 - \theta_2)
        + \sigma_2\psi_2/2 - \sigma_1\psi_1/2\big]$.
        The first mesh of each group of meshes joined through shared gears is at phase 0 (the
        clocking of two gears on one shaft is an assembly choice, not geometry); the others
        follow through the gears they share. With `mesh_phasing = False`, all zeros.

        **Arguments:**
        - `centre_distances`: the operating centre distance of each mesh, m (default
          :func:`operating_centre_distance`).
        """
        n_m = len(self.meshes)
        if not self.mesh_phasing:
            return (0.0,) * n_m
        if centre_distances is None:
            centre_distances = tuple(operating_centre_distance(m.pair) for m in self.meshes)
        ratios = self.layout(centre_distances).ratios

        def inv(a):
            return math.tan(a) - a

        def offset(k: int, side: str) -> float:
            gp = self.meshes[k].pair
            alpha_t = math.atan(math.tan(gp.pressure_angle_n) / math.cos(gp.helix_angle))
            a_ref = 0.5 * gp.module_n / math.cos(gp.helix_angle) * (gp.teeth1 + gp.teeth2)
            alpha_wt = math.acos(a_ref * math.cos(alpha_t) / centre_distances[k])
            a_side = side == "gear_a"
            z = gp.teeth1 if a_side else gp.teeth2
            x = gp.profile_shift1 if a_side else gp.profile_shift2
            theta = gp.position_angle + (0.0 if a_side else math.pi)
            sigma = 1.0 if a_side else -1.0
            w = math.copysign(1.0, ratios[self.gear(getattr(self.meshes[k], side))[0]])
            half = (0.5 * math.pi + 2.0 * x * math.tan(gp.pressure_angle_n)) / z + inv(
                alpha_t) - inv(alpha_wt)
            return z / (2.0 * math.pi) * (-w * theta + sigma * half)

        phase: list[float | None] = [None] * n_m
        clock: dict[str, float] = {}
        for k0 in range(n_m):
            if phase[k0] is not None:
                continue
            m0 = self.meshes[k0]
            phase[k0] = 0.0
            clock[m0.gear_a] = -offset(k0, "gear_a")
            clock[m0.gear_b] = -offset(k0, "gear_b")
            changed = True
            while changed:  # through the gears the meshes share
                changed = False
                for k, m in enumerate(self.meshes):
                    if phase[k] is not None:
                        continue
                    for side, other in (("gear_a", "gear_b"), ("gear_b", "gear_a")):
                        g = getattr(m, side)
                        if g in clock:
                            phase[k] = (clock[g] + offset(k, side)) % 1.0
                            clock.setdefault(getattr(m, other), phase[k] - offset(k, other))
                            changed = True
                            break
        # a whole number of base pitches (up to round-off) is phase 0 exactly
        return tuple(0.0 if min(p % 1.0, 1.0 - p % 1.0) < 1e-9 else float(p % 1.0)
                     for p in phase)

    # ------------------------------------------------------------------ the alias
    @classmethod
    def from_case(cls, case: Case) -> Train:
        """A two-shaft :class:`jaxgear.Case` as a one-mesh train (docs/gear-trains.md).

        The shafts are named ``driving`` and ``driven`` (the bearings' `shaft` values), their
        gears ``gear1`` and ``gear2`` on their first gear-mesh nodes, the mesh ``mesh``, and the
        one output ``output`` is the load coupling on the driven shaft's power output node.
        """
        shafts = []
        for which, s, g in (("driving", case.driving_shaft, "gear1"),
                            ("driven", case.driven_shaft, "gear2")):
            kw = {f.name: getattr(s, f.name) for f in dataclasses.fields(Shaft)}
            kw["name"] = which
            shafts.append(TrainShaft(**kw, gears=(Gear(g, s.node("gear_mesh").name),)))
        return cls(
            name=case.name,
            shafts=tuple(shafts),
            meshes=(TrainMesh("mesh", "gear1", "gear2", case.gear_pair),),
            bearings=case.bearings,
            casing=case.casing,
            operating=case.operating,
            input_shaft="driving",
            outputs=(Output("output", "driven", case.driven_shaft.node("power_output").name),),
            settings=case.settings,
            description=case.description,
        )
