"""The case data model: plain, validated, immutable data describing one gearbox.

A :class:`Case` says everything :func:`jaxgear.build` needs: the two gear shafts (stepped
Timoshenko shafts with disks and condensation nodes), the gear pair, the four bearings, the
casing, the operating point and the solver/output settings (MODEL.md §1–§8, DESIGN.md).

Everything in a `Case` is SI (m, kg, s, N, Pa, rad). Case *files* (TOML) use engineering units
at the edge: each field that has a unit is written with the unit as a key suffix
(``length_mm = 40.0``, ``speed_rpm = 1500.0``), converted once to SI by :func:`load_case` and
back by :func:`save_case`. The unit of every field is in its metadata (``unit``), which is also
what :func:`case_reference` prints, so the file format documentation is generated from the data
model itself.

Validation happens at construction: every class checks its fields in ``__post_init__`` and
raises ``ValueError`` naming the class, the field, the value and what was expected.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any, get_args, get_origin, get_type_hints

from . import units as _u
from .substructure import NODE_KINDS

__all__ = [
    "Material",
    "ShaftSegment",
    "Disk",
    "Node",
    "Shaft",
    "GearPair",
    "Bearing",
    "BoxCasing",
    "MatrixCasing",
    "MeshCasing",
    "Operating",
    "Settings",
    "Case",
    "CaseError",
    "load_case",
    "save_case",
    "case_to_toml",
    "case_to_dict",
    "case_from_dict",
    "case_reference",
]

FORMAT_VERSION = 1

# unit name -> factor to SI
UNITS: dict[str, float] = {
    "m": 1.0,
    "mm": _u.MM,
    "um": _u.UM,
    "deg": _u.DEG,
    "rpm": _u.RPM,
    "kW": _u.KW,
    "GPa": _u.GPA,
    "kg": 1.0,
    "kg_m2": 1.0,
    "kg_m3": 1.0,
    "N_per_m": 1.0,
    "Nm_per_rad": 1.0,
    "Ns_per_m": 1.0,
    "Nms_per_rad": 1.0,
    "Nm": 1.0,
    "s": 1.0,
    "Hz": 1.0,
    "g": _u.G0,
}


class CaseError(ValueError):
    """A case (or case file) is invalid. The message names the field and the value."""


def _f(unit: str | None = None, doc: str = "", **kw) -> Any:
    return field(metadata={"unit": unit, "doc": doc}, **kw)


def _err(obj, name, value, expected):
    raise CaseError(f"{type(obj).__name__}.{name} = {value!r}: {expected}")


def _positive(obj, *names):
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            _err(obj, n, v, "must be a finite number > 0")


def _nonneg(obj, *names):
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            _err(obj, n, v, "must be a finite number >= 0")


def _finite(obj, *names):
    for n in names:
        v = getattr(obj, n)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                _err(obj, n, v, "must be finite numbers")


def _coerce_floats(obj):
    """Turn ints into floats and lists into tuples for float-typed fields (TOML gives ints)."""
    hints = get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        t = hints[f.name]
        if t is float and isinstance(v, int) and not isinstance(v, bool):
            object.__setattr__(obj, f.name, float(v))
        elif get_origin(t) is tuple and isinstance(v, list):
            object.__setattr__(obj, f.name, tuple(v))
            v = tuple(v)
        if get_origin(t) is tuple and get_args(t)[:1] == (float,) and isinstance(v, tuple):
            object.__setattr__(
                obj,
                f.name,
                tuple(float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in v),
            )


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material."""

    name: str = _f(doc="label", default="steel")
    E: float = _f("GPa", "Young's modulus", default=206e9)
    nu: float = _f(None, "Poisson's ratio", default=0.3)
    rho: float = _f("kg_m3", "density", default=7850.0)

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "E", "rho")
        if not (isinstance(self.nu, float) and 0.0 < self.nu < 0.5):
            _err(self, "nu", self.nu, "Poisson's ratio must be in (0, 0.5)")


@dataclass(frozen=True)
class ShaftSegment:
    """A cylindrical (possibly hollow) shaft segment, laid end to end along the shaft axis."""

    length: float = _f("mm", "segment length")
    d_outer: float = _f("mm", "outer diameter")
    d_inner: float = _f("mm", "bore diameter (0 = solid)", default=0.0)

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "length", "d_outer")
        _nonneg(self, "d_inner")
        if self.d_inner >= self.d_outer:
            _err(self, "d_inner", self.d_inner, f"must be smaller than d_outer={self.d_outer!r} m")


@dataclass(frozen=True)
class Disk:
    """A rigid body (gear body, coupling) attached at an axial position of a shaft."""

    name: str = _f(doc="label")
    z: float = _f("mm", "axial position from the shaft start")
    mass: float = _f("kg", "mass")
    Id: float = _f("kg_m2", "diametral moment of inertia about the disk centre")
    Ip: float = _f("kg_m2", "polar moment of inertia about the shaft axis")

    def __post_init__(self):
        _coerce_floats(self)
        _finite(self, "z")
        _nonneg(self, "z", "mass", "Id", "Ip")


@dataclass(frozen=True)
class Node:
    """A condensation node of a shaft (MODEL.md §2.4), at an axial position."""

    name: str = _f(doc="label, unique within the shaft")
    kind: str = _f(doc=f"one of {', '.join(NODE_KINDS)}")
    z: float = _f("mm", "axial position from the shaft start")

    def __post_init__(self):
        _coerce_floats(self)
        if self.kind not in NODE_KINDS:
            _err(self, "kind", self.kind, f"unknown node kind; expected one of {NODE_KINDS}")
        _finite(self, "z")
        _nonneg(self, "z")


@dataclass(frozen=True)
class Shaft:
    """A stepped gear shaft: segments from its start, disks, and condensation nodes.

    The shaft axis is parallel to body z; the driving shaft's passes through the origin, the
    driven shaft's through the centre-distance point (MODEL.md §1). Axial positions `z` of
    disks and nodes are measured from the shaft start, which sits at body `z = z_start`.
    """

    name: str = _f(doc="label")
    segments: tuple[ShaftSegment, ...] = _f(doc="segments from the shaft start")
    nodes: tuple[Node, ...] = _f(doc="condensation nodes")
    disks: tuple[Disk, ...] = _f(doc="rigid bodies", default=())
    material: Material = _f(doc="shaft material", default_factory=Material)
    z_start: float = _f("mm", "body-frame z of the shaft start", default=0.0)
    element_length: float = _f("mm", "largest beam element length", default=0.01)

    def __post_init__(self):
        _coerce_floats(self)
        _finite(self, "z_start")
        _positive(self, "element_length")
        if len(self.segments) == 0:
            _err(self, "segments", self.segments, "a shaft needs at least one segment")
        if len(self.nodes) < 2:
            _err(self, "nodes", [n.name for n in self.nodes], "a shaft needs >= 2 condensation nodes")
        names = [n.name for n in self.nodes]
        if len(set(names)) != len(names):
            _err(self, "nodes", names, "condensation node names must be unique")
        total = self.length
        for n in self.nodes:
            if n.z > total + 1e-12:
                _err(self, f"nodes[{n.name!r}].z", n.z, f"lies beyond the shaft end at {total} m")
        for d in self.disks:
            if d.z > total + 1e-12:
                _err(self, f"disks[{d.name!r}].z", d.z, f"lies beyond the shaft end at {total} m")

    @property
    def length(self) -> float:
        return sum(s.length for s in self.segments)

    def node(self, kind: str) -> Node:
        """The first node of `kind` (raises CaseError if there is none)."""
        for n in self.nodes:
            if n.kind == kind:
                return n
        raise CaseError(f"Shaft {self.name!r} has no condensation node of kind {kind!r}")

    def nodes_of(self, kind: str) -> tuple[Node, ...]:
        return tuple(n for n in self.nodes if n.kind == kind)


@dataclass(frozen=True)
class GearPair:
    """A parallel-axis involute gear pair (ISO 21771) and its mesh settings (MODEL.md §3)."""

    module_n: float = _f("mm", "normal module m_n")
    pressure_angle_n: float = _f("deg", "normal pressure angle alpha_n")
    helix_angle: float = _f("deg", "reference helix angle beta (0 = spur)")
    teeth1: int = _f(doc="teeth of the driving gear z1")
    teeth2: int = _f(doc="teeth of the driven gear z2")
    face_width1: float = _f("mm", "face width of the driving gear")
    face_width2: float = _f("mm", "face width of the driven gear")
    profile_shift1: float = _f(None, "profile shift coefficient x1", default=0.0)
    profile_shift2: float = _f(None, "profile shift coefficient x2", default=0.0)
    addendum: float = _f(None, "addendum coefficient h_a*", default=1.0)
    dedendum: float = _f(None, "dedendum coefficient h_f*", default=1.25)
    root_radius: float = _f(None, "root fillet radius coefficient rho_f*", default=0.38)
    center_distance: float = _f("mm", "operating centre distance (0 = reference)", default=0.0)
    position_angle: float = _f("deg", "position angle gamma of the driven shaft", default=0.0)
    tip_diameter1: float = _f("mm", "tip diameter d_a1 as drawn (0 = basic rack)", default=0.0)
    tip_diameter2: float = _f("mm", "tip diameter d_a2 as drawn (0 = basic rack)", default=0.0)
    root_diameter1: float = _f("mm", "root diameter d_f1 as drawn (0 = basic rack)", default=0.0)
    root_diameter2: float = _f("mm", "root diameter d_f2 as drawn (0 = basic rack)", default=0.0)
    bore_diameter1: float = _f(
        "mm", "gear-body bore for the tooth stiffness (0 = shaft outer diameter at the gear)",
        default=0.0)
    bore_diameter2: float = _f(
        "mm", "gear-body bore for the tooth stiffness (0 = shaft outer diameter at the gear)",
        default=0.0)
    material: Material = _f(doc="gear material", default_factory=Material)
    backlash: float = _f("um", "nominal normal backlash (full gap)", default=100e-6)
    backlash_smoothing: float = _f("um", "dead-zone smoothing width eps (0 = 5% of half gap)", default=0.0)
    contact_smoothing: float = _f("mm", "tooth entry/exit smoothing along the LoA (0 = auto)", default=0.0)
    n_slices: int = _f(doc="slices across the face width (helical slicing method)", default=16)
    te_amplitudes: tuple[float, ...] = _f("um", "static TE amplitudes at 1, 2, ... x f_m", default=())
    te_phases: tuple[float, ...] = _f("deg", "phases of the TE harmonics", default=())
    runout1: float = _f("um", "once-per-rev runout of gear 1 on the LoA (amplitude)", default=0.0)
    runout2: float = _f("um", "once-per-rev runout of gear 2 on the LoA (amplitude)", default=0.0)
    damping_ratio: float = _f(None, "mesh damping ratio zeta_m", default=0.05)
    stiffness_model: str = _f(doc="'potential_energy' or 'iso6336'", default="potential_energy")

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "module_n", "pressure_angle_n", "face_width1", "face_width2", "addendum",
                  "dedendum", "root_radius")
        _nonneg(self, "center_distance", "backlash", "backlash_smoothing", "contact_smoothing",
                "runout1", "runout2", "damping_ratio", "tip_diameter1", "tip_diameter2",
                "root_diameter1", "root_diameter2", "bore_diameter1", "bore_diameter2")
        _finite(self, "helix_angle", "profile_shift1", "profile_shift2", "position_angle",
                "te_amplitudes", "te_phases")
        for n in ("teeth1", "teeth2", "n_slices"):
            v = getattr(self, n)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                _err(self, n, v, "must be an integer >= 1")
        if not self.pressure_angle_n < math.radians(45):
            _err(self, "pressure_angle_n", self.pressure_angle_n, "must be below 45 deg")
        if not abs(self.helix_angle) < math.radians(45):
            _err(self, "helix_angle", self.helix_angle, "|beta| must be below 45 deg")
        if len(self.te_phases) not in (0, len(self.te_amplitudes)):
            _err(self, "te_phases", self.te_phases,
                 f"needs one phase per TE amplitude ({len(self.te_amplitudes)}) or none")
        if self.stiffness_model not in ("potential_energy", "iso6336"):
            _err(self, "stiffness_model", self.stiffness_model,
                 "expected 'potential_energy' or 'iso6336'")

    @property
    def face_width(self) -> float:
        """Effective (common) face width, m."""
        return min(self.face_width1, self.face_width2)


@dataclass(frozen=True)
class Bearing:
    """A rolling bearing joining a shaft journal node to a casing bore node (MODEL.md §4).

    Stiffness and damping are diagonal in the body frame: radial (x and y), axial (z), tilting
    (θx, θy); θz is free (no torsional stiffness) unless `k_torsion` > 0.
    """

    name: str = _f(doc="label")
    shaft: str = _f(doc="'driving' or 'driven'")
    shaft_node: str = _f(doc="journal node name on the shaft")
    casing_node: str = _f(doc="bore node name on the casing")
    k_radial: float = _f("N_per_m", "radial stiffness (x and y)")
    k_axial: float = _f("N_per_m", "axial stiffness (z)")
    k_tilt: float = _f("Nm_per_rad", "tilting stiffness (θx and θy)")
    k_torsion: float = _f("Nm_per_rad", "torsional stiffness (θz), normally 0", default=0.0)
    c_radial: float = _f("Ns_per_m", "radial damping", default=0.0)
    c_axial: float = _f("Ns_per_m", "axial damping", default=0.0)
    c_tilt: float = _f("Nms_per_rad", "tilting damping", default=0.0)

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "k_radial", "k_axial")
        _nonneg(self, "k_tilt", "k_torsion", "c_radial", "c_axial", "c_tilt")
        if self.shaft not in ("driving", "driven"):
            _err(self, "shaft", self.shaft, "expected 'driving' or 'driven'")


@dataclass(frozen=True)
class BoxCasing:
    """A parametric hollow box casing meshed with solid elements (MODEL.md §2.2).

    The bearing bores sit in the two end walls (normal to z) at the shaft axes; the bore
    centres are taken from the shafts' bearing nodes. Mounting feet on the bottom face are fixed.
    """

    center: tuple[float, ...] = _f("mm", "box centre (x, y, z) in the body frame")
    size: tuple[float, ...] = _f("mm", "outer size (Lx, Ly, Lz)")
    wall: float = _f("mm", "side wall thickness")
    end_wall: float = _f("mm", "end wall thickness (bearing walls)")
    bore_radii: tuple[float, ...] = _f("mm", "bore radius per bearing, in bearing order")
    measurement_point: tuple[float, ...] = _f("mm", "accelerometer position (x, y, z)")
    foot_size: float = _f("mm", "side length of the square mounting feet", default=0.03)
    material: Material = _f(doc="casing material",
                            default_factory=lambda: Material("aluminium", 71e9, 0.33, 2800.0))
    mesh_size: float = _f("mm", "target element size", default=0.02)

    def __post_init__(self):
        _coerce_floats(self)
        for n, k in (("center", 3), ("size", 3), ("measurement_point", 3)):
            v = getattr(self, n)
            if len(v) != k:
                _err(self, n, v, f"needs {k} values")
        _finite(self, "center", "measurement_point")
        if any(s <= 0 for s in self.size):
            _err(self, "size", self.size, "all sizes must be > 0")
        _positive(self, "wall", "end_wall", "foot_size", "mesh_size")
        if any(r <= 0 for r in self.bore_radii):
            _err(self, "bore_radii", self.bore_radii, "all radii must be > 0")
        if 2 * self.wall >= min(self.size[0], self.size[1]):
            _err(self, "wall", self.wall, "must be less than half the box width/height")
        if 2 * self.end_wall >= self.size[2]:
            _err(self, "end_wall", self.end_wall, "must be less than half the box length")


@dataclass(frozen=True)
class MatrixCasing:
    """An already-reduced casing: K and M (Matrix Market) at named 6-DOF nodes."""

    K_path: str = _f(doc="Matrix Market file of the reduced stiffness")
    M_path: str = _f(doc="Matrix Market file of the reduced mass")
    node_names: tuple[str, ...] = _f(doc="node names in matrix order")
    node_kinds: tuple[str, ...] = _f(doc="node kinds ('bearing', 'measurement')")
    node_positions: tuple[float, ...] = _f("mm", "node positions, flattened (x, y, z) per node")

    def __post_init__(self):
        _coerce_floats(self)
        if len(self.node_kinds) != len(self.node_names):
            _err(self, "node_kinds", self.node_kinds, "needs one kind per node name")
        if len(self.node_positions) != 3 * len(self.node_names):
            _err(self, "node_positions", self.node_positions, "needs 3 values per node")
        for k in self.node_kinds:
            if k not in NODE_KINDS:
                _err(self, "node_kinds", k, f"unknown node kind; expected one of {NODE_KINDS}")


@dataclass(frozen=True)
class MeshCasing:
    """A user casing mesh (any format meshio reads) with named node sets."""

    path: str = _f(doc="mesh file")
    bore_node_sets: tuple[str, ...] = _f(doc="node-set name per bearing bore, in bearing order")
    measurement_node_set: str = _f(doc="node set of the accelerometer")
    fixed_node_set: str = _f(doc="node set fixed to the airframe (mounting feet)")
    material: Material = _f(doc="casing material",
                            default_factory=lambda: Material("aluminium", 71e9, 0.33, 2800.0))


@dataclass(frozen=True)
class Operating:
    """The operating point: input speed and power, and the driven machine (MODEL.md §6).

    The input torque `P / Ω_in` is applied at the driving shaft's power input node. The driven
    machine is a torsional coupling of stiffness `load_stiffness` from the power output node to
    the body; its static twist carries the load torque, so the mean mesh force carries the
    transmitted torque and the drivetrain has no free rigid-body rotation (DOCS: gearbox.py).
    """

    speed: float = _f("rpm", "input (driving shaft) speed, positive about +z")
    power: float = _f("kW", "transmitted power")
    load_stiffness: float = _f("Nm_per_rad", "torsional stiffness of the load coupling", default=2e4)
    load_damping_ratio: float = _f(None, "damping ratio of the load coupling mode", default=0.1)

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "speed", "load_stiffness")
        _nonneg(self, "power", "load_damping_ratio")


@dataclass(frozen=True)
class Settings:
    """Solver and output settings (overridable per call of `simulate`)."""

    duration: float = _f("s", "simulated time kept after the transient", default=0.05)
    transient: float = _f("s", "time discarded before the kept window", default=0.02)
    sample_rate: float = _f("Hz", "output sampling rate", default=25600.0)
    # rtol 1e-4 chosen by measurement (AGB, +50 g, 0.05 s against rtol 1e-9): bearing loads
    # 6.5e-7, DTE RMS 3.6e-8, casing acceleration RMS 2.4e-6 relative error, 0.64x the steps
    # of rtol 1e-5 (benchmarks/README.md)
    rtol: float = _f(None, "relative tolerance of the adaptive solver", default=1e-4)
    atol: float = _f(None, "absolute tolerance (scaled state units, see solve.py)", default=1e-6)
    cutoff_frequency: float = _f("Hz", "modes of the linear system kept up to", default=8000.0)
    modal_damping_ratio: float = _f(None, "structural damping ratio of every kept mode", default=0.02)
    max_steps: int = _f(doc="step limit of the ODE solver", default=200000)

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "duration", "sample_rate", "rtol", "atol", "cutoff_frequency")
        _nonneg(self, "transient", "modal_damping_ratio")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            _err(self, "max_steps", self.max_steps, "must be an integer >= 1")


@dataclass(frozen=True)
class Case:
    """A complete gearbox case (MODEL.md §8)."""

    name: str = _f(doc="case name")
    driving_shaft: Shaft = _f(doc="driving gear shaft (pinion)")
    driven_shaft: Shaft = _f(doc="driven gear shaft (wheel)")
    gear_pair: GearPair = _f(doc="the gear pair")
    bearings: tuple[Bearing, ...] = _f(doc="bearings 1..4 (DESIGN.md numbering)")
    casing: BoxCasing | MatrixCasing | MeshCasing = _f(doc="casing")
    operating: Operating = _f(doc="operating point")
    settings: Settings = _f(doc="solver and output settings", default_factory=Settings)
    description: str = _f(doc="free text: where each parameter comes from", default="")

    def __post_init__(self):
        if isinstance(self.bearings, list):
            object.__setattr__(self, "bearings", tuple(self.bearings))
        if len(self.bearings) != 4:
            _err(self, "bearings", len(self.bearings), "exactly 4 bearings are expected")
        for i, b in enumerate(self.bearings):
            shaft = self.driving_shaft if b.shaft == "driving" else self.driven_shaft
            if b.shaft_node not in [n.name for n in shaft.nodes]:
                _err(self, f"bearings[{i}].shaft_node", b.shaft_node,
                     f"no such node on shaft {shaft.name!r}; nodes are {[n.name for n in shaft.nodes]}")
        for s, kinds in ((self.driving_shaft, ("gear_mesh", "power_input")),
                         (self.driven_shaft, ("gear_mesh", "power_output"))):
            for k in kinds:
                s.node(k)
        if isinstance(self.casing, BoxCasing) and len(self.casing.bore_radii) != 4:
            _err(self, "casing.bore_radii", self.casing.bore_radii, "needs 4 radii (one per bearing)")


# --------------------------------------------------------------------------------------------
# TOML I/O


def _to_unit(v: float, fac: float) -> float:
    """`v / fac`, nudged by a few ulps where needed so that `load_case` gets `v` back exactly."""
    x = v / fac
    if x * fac == v or not math.isfinite(x):
        return x
    for direction in (math.inf, -math.inf):
        y = x
        for _ in range(4):
            y = math.nextafter(y, direction)
            if y * fac == v:
                return y
    return x


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _prefix(where: str) -> str:
    return f"{where}: " if where else ""


def _to_toml_value(obj) -> Any:
    if dataclasses.is_dataclass(obj):
        out: dict[str, Any] = {}
        if isinstance(obj, (BoxCasing, MatrixCasing, MeshCasing)):
            out["type"] = type(obj).__name__
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            unit = f.metadata.get("unit")
            key = f"{f.name}_{unit}" if unit else f.name
            if unit:
                fac = UNITS[unit]
                v = tuple(_to_unit(x, fac) for x in v) if isinstance(v, tuple) else _to_unit(v, fac)
            out[key] = _to_toml_value(v)
        return out
    if isinstance(obj, tuple):
        return [_to_toml_value(x) for x in obj]
    return obj


def case_to_dict(case: Case) -> dict:
    """The case as a TOML-ready dict in engineering units (unit-suffixed keys)."""
    d = _to_toml_value(case)
    return {"jaxgear_version": FORMAT_VERSION, **d}


def _field_key(f) -> str:
    unit = f.metadata.get("unit")
    return f"{f.name}_{unit}" if unit else f.name


def _unknown_key_message(cls, key: str) -> str | None:
    """If `key` is a known field written with the wrong (or no) unit suffix, say so."""
    best = None
    for f in dataclasses.fields(cls):
        if key == f.name or key.startswith(f.name + "_"):
            if best is None or len(f.name) > len(best.name):
                best = f
    if best is None or key == _field_key(best):
        return None
    unit = best.metadata.get("unit")
    if unit:
        return (f"field {best.name!r} is given in {unit}; write it as "
                f"{_field_key(best)!r} (units: {', '.join(UNITS)})")
    return f"field {best.name!r} has no unit; write it as {best.name!r}"


def _from_dict(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise CaseError(f"{_prefix(where)}expected a table, got {data!r}")
    hints = get_type_hints(cls)
    data = dict(data)
    kwargs = {}
    data.pop("type", None)
    for k in data:
        if not isinstance(k, str) or k in [_field_key(f) for f in dataclasses.fields(cls)]:
            continue
        msg = _unknown_key_message(cls, k)
        if msg is not None:
            raise CaseError(f"{_join(where, k)}: wrong unit: {msg}")
    for f in dataclasses.fields(cls):
        unit = f.metadata.get("unit")
        key = _field_key(f)
        if key not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise CaseError(f"{_prefix(where)}missing field {key!r}")
            continue
        v = data.pop(key)
        t = hints[f.name]
        kwargs[f.name] = _convert(t, v, unit, _join(where, key))
    if data:
        known = [_field_key(f) for f in dataclasses.fields(cls)]
        raise CaseError(f"{_prefix(where)}unknown field(s) {sorted(data)} in {cls.__name__}; "
                        f"known fields are {known}")
    try:
        return cls(**kwargs)
    except CaseError as e:
        raise CaseError(f"{_prefix(where)}{e}") from None
    except TypeError as e:
        raise CaseError(f"{_prefix(where)}{e}") from None


def _convert(t, v, unit, where):
    origin = get_origin(t)
    if dataclasses.is_dataclass(t):
        return _from_dict(t, v, where)
    if origin is tuple:
        if not isinstance(v, list):
            raise CaseError(f"{where} = {v!r}: expected a list")
        (et, *_) = get_args(t)
        return tuple(_convert(et, x, unit, f"{where}[{i}]") for i, x in enumerate(v))
    if t is BoxCasing | MatrixCasing | MeshCasing or str(t).startswith("jaxgear.case.BoxCasing"):
        if not isinstance(v, dict):
            raise CaseError(f"{where} = {v!r}: expected a table")
        kind = v.get("type", "BoxCasing")
        classes = {c.__name__: c for c in (BoxCasing, MatrixCasing, MeshCasing)}
        if kind not in classes:
            raise CaseError(f"{where}.type = {kind!r}: expected one of {sorted(classes)}")
        return _from_dict(classes[kind], v, where)
    if t is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CaseError(f"{where} = {v!r}: expected a number")
        return float(v) * (UNITS[unit] if unit else 1.0)
    if t is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise CaseError(f"{where} = {v!r}: expected an integer")
        return v
    if t is str:
        if not isinstance(v, str):
            raise CaseError(f"{where} = {v!r}: expected a string")
        return v
    return v


def case_from_dict(data: dict, where: str = "case") -> Case:
    """Build a :class:`Case` from a dict in engineering units (the TOML layout).

    Errors name the field by its path in the file (`gear_pair.module_n_mm`), after `where`.
    """
    data = dict(data)
    version = data.pop("jaxgear_version", None)
    if version is None:
        raise CaseError(f"{_prefix(where)}missing 'jaxgear_version' stamp "
                        f"(current: {FORMAT_VERSION})")
    if version != FORMAT_VERSION:
        raise CaseError(f"{_prefix(where)}jaxgear_version = {version!r} is not supported "
                        f"(this jaxgear reads version {FORMAT_VERSION})")
    try:
        return _from_dict(Case, data, "")
    except CaseError as e:
        if not where:
            raise
        raise CaseError(f"{where}: {e}") from None


def load_case(path: str | pathlib.Path) -> Case:
    """Read a case from a TOML file (engineering units at the edge, see :func:`case_reference`).

    Every error is a :class:`CaseError` whose message starts with the file name, then the
    field path (`path.toml: gear_pair.module_n_mm = 'x': expected a number`).
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise CaseError(f"{path}: no such case file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise CaseError(f"{path}: malformed TOML: {e}") from None
    return case_from_dict(data, where=str(path))


def case_to_toml(case: Case) -> str:
    """The case file text of `case` (what :func:`save_case` writes)."""
    return _toml_dumps(case_to_dict(case))


def save_case(case: Case, path: str | pathlib.Path) -> None:
    """Write `case` as TOML; :func:`load_case` reads it back equal (exactly, float for float)."""
    pathlib.Path(path).write_text(case_to_toml(case), encoding="utf-8")


# A minimal TOML writer for the case layout (tables, arrays of tables, strings, numbers and
# arrays of them), so that saving needs no dependency beyond the standard library's reader.
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _toml_str(k)


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007F")


def _toml_scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} value {v!r} to TOML")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def _toml_table(d: dict, path: list[str], lines: list[str]) -> None:
    for k, v in d.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_toml_key(k)} = {_toml_scalar(v)}")
    for k, v in d.items():
        sub = [*path, _toml_key(k)]
        if isinstance(v, dict):
            lines += ["", f"[{'.'.join(sub)}]"]
            _toml_table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{'.'.join(sub)}]]"]
                _toml_table(item, sub, lines)


def _toml_dumps(d: dict) -> str:
    lines: list[str] = []
    _toml_table(d, [], lines)
    return "\n".join(lines) + "\n"


def case_reference() -> str:
    """A Markdown reference of every case-file field with its unit and meaning."""
    lines = ["# Case file reference", "",
             f"Every case file starts with `jaxgear_version = {FORMAT_VERSION}`. Keys carry their "
             "unit as a suffix; values are converted to SI on load.", ""]
    for cls in (Case, Shaft, ShaftSegment, Disk, Node, Material, GearPair, Bearing, BoxCasing,
                MatrixCasing, MeshCasing, Operating, Settings):
        lines += [f"## `{cls.__name__}`", "", (cls.__doc__ or "").strip().splitlines()[0], "",
                  "| key | meaning | default |", "|---|---|---|"]
        for f in dataclasses.fields(cls):
            unit = f.metadata.get("unit")
            key = f"{f.name}_{unit}" if unit else f.name
            if f.default is not dataclasses.MISSING:
                dv = f.default
                if unit and isinstance(dv, float):
                    dv = dv / UNITS[unit]
                default = repr(dv)
            elif f.default_factory is not dataclasses.MISSING:
                default = "(table)"
            else:
                default = "required"
            lines.append(f"| `{key}` | {f.metadata.get('doc', '')} | {default} |")
        lines.append("")
    return "\n".join(lines)
