"""The case data model: plain, validated, immutable data describing one gearbox.

A :class:`Case` says everything :func:`jaxgear.build` needs: the two gear shafts (stepped
Timoshenko shafts with disks and condensation nodes), the gear pair, the bearings, the
casing, the operating point and the solver/output settings (docs/case-file.md).

Everything in a `Case` is SI (m, kg, s, N, Pa, rad). Each field that has a unit names it in
its metadata (``unit``); case *files* (TOML, read and written by :mod:`jaxgear.casefile`)
write that unit as a key suffix (``length_mm = 40.0``, ``speed_rpm = 1500.0``) and convert at
the edge. This module does no file I/O.

Validation happens at construction: every class checks its fields in ``__post_init__`` and
raises :class:`CaseError` naming the class, the field, the value and what was expected.
"""

# Fields are declared with `_f`, a thin wrapper of `dataclasses.field` that adds the unit and
# doc metadata; it returns a fresh Field each call, which is what RUF009 guards against.
# ruff: noqa: RUF009

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

from ._fields import CaseError
from ._fields import check_finite as _finite
from ._fields import check_nonneg as _nonneg
from ._fields import check_positive as _positive
from ._fields import coerce_floats as _coerce_floats
from ._fields import raise_field_error as _err
from ._fields import unit_field as _f
from .substructure import NODE_KINDS

__all__ = [
    "BallBearing",
    "Bearing",
    "BearingSpec",
    "BoxCasing",
    "Case",
    "CaseError",
    "CasingSpec",
    "Disk",
    "ElementSpec",
    "GearPair",
    "Material",
    "MatrixCasing",
    "MeshCasing",
    "Node",
    "Operating",
    "RigidCasing",
    "RollerBearing",
    "RollingBearingSpec",
    "Settings",
    "Shaft",
    "ShaftSegment",
]

class ElementSpec:
    """Base of the case-side element families that a case file selects by ``type = "..."``.

    A *family* (:class:`CasingSpec`, :class:`BearingSpec`, ...) is an abstract subclass that
    sets `family` (its name in messages) and `default_type` (the type a case file gets when it
    gives no ``type`` key). A concrete element type is a frozen dataclass below its family
    that sets the class attribute `type_name` (and, optionally, `type_aliases`: other names
    accepted on reading). The registry is the class tree itself: :meth:`spec_types` finds
    every concrete subclass, so an element type defined anywhere (a test file, a user module)
    is readable from a case file as soon as its class exists. Only concrete types (those that
    set `type_name` themselves) can be instantiated.
    """

    family: ClassVar[str] = "element"
    default_type: ClassVar[str | None] = None
    type_name: ClassVar[str]
    type_aliases: ClassVar[tuple[str, ...]] = ()

    def __new__(cls, *args: Any, **kwargs: Any):
        if "type_name" not in vars(cls):
            raise TypeError(f"{cls.__name__} is abstract; use one of its types "
                            f"{sorted(cls.spec_types())}")
        return super().__new__(cls)

    @classmethod
    def type_names(cls) -> tuple[str, ...]:
        """The names a case file may give this concrete type: `type_name`, then its own aliases."""
        return (cls.type_name, *vars(cls).get("type_aliases", ()))

    @classmethod
    def spec_types(cls) -> dict[str, type]:
        """The concrete types at or below `cls`, by type name (sorted).

        **Returns:** a new dict ``{type_name: class}``; raises `TypeError` if two classes
        claim the same name or alias.
        """
        out: dict[str, type] = {}
        claimed: dict[str, type] = {}
        stack = [cls]
        while stack:
            c = stack.pop()
            stack.extend(c.__subclasses__())
            if "type_name" in vars(c):
                for name in c.type_names():
                    if name in claimed and claimed[name] is not c:
                        raise TypeError(f"{cls.family} type name {name!r} is claimed by both "
                                        f"{claimed[name].__qualname__} and {c.__qualname__}")
                    claimed[name] = c
                out[c.type_name] = c
        return dict(sorted(out.items()))

    @classmethod
    def spec_type(cls, name: str | None = None) -> type:
        """The concrete type called `name` (a type name or an alias; None: the default type).

        **Arguments:**
        - `name`: the ``type = "..."`` value of a case file.

        **Returns:** the class. An unknown name raises :class:`CaseError` listing the known
        names, with a "did you mean" suggestion when one is close.
        """
        if name is None:
            name = cls.default_type
        types = cls.spec_types()
        by_name = {n: c for c in types.values() for n in c.type_names()}
        if isinstance(name, str) and name in by_name:
            return by_name[name]
        known = ", ".join(repr(n) for n in types)
        msg = f"unknown {cls.family} type {name!r}; known types are {known}"
        if isinstance(name, str):
            lower = {n.lower(): n for n in by_name}
            close = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.6)
            if close:
                msg += f" (did you mean {by_name[lower[close[0]]].type_name!r}?)"
        raise CaseError(msg)


class CasingSpec(ElementSpec):
    """Abstract casing: what the bearings' outer races sit in (docs/casing.md).

    Concrete types: :class:`BoxCasing` (``"box"``), :class:`MeshCasing` (``"mesh"``),
    :class:`MatrixCasing` (``"matrix"``), :class:`RigidCasing` (``"rigid"``).
    """

    family = "casing"
    default_type = "box"

    def check_bearings(self, bearings: tuple[BearingSpec, ...]) -> None:
        """Raise :class:`CaseError` if this casing cannot carry `bearings` (default: any)."""


@dataclass(frozen=True)
class BearingSpec(ElementSpec):
    """Abstract bearing: joins a shaft journal node to a casing bore node (docs/bearings.md).

    The fields here are common to every bearing type; concrete types add their own.
    Concrete types: :class:`Bearing` (``"linear"``, the default when ``type`` is absent).
    """

    family: ClassVar[str] = "bearing"
    default_type: ClassVar[str | None] = "linear"

    name: str = _f(doc="label")
    # in a gear train (jaxgear.train) the name of one of its shafts
    shaft: str = _f(doc="'driving' or 'driven'")
    shaft_node: str = _f(doc="journal node name on the shaft")
    casing_node: str = _f(doc="bore node name on the casing")

    def __post_init__(self):
        # which names are valid depends on the container (a Case's two shafts, or a gear
        # train's named shafts): the container checks them
        if not (isinstance(self.shaft, str) and self.shaft):
            _err(self, "shaft", self.shaft, "expected a shaft name ('driving' or 'driven')")

    def element(self, *, shaft_dofs: tuple[int, ...], casing_dofs: tuple[int, ...] | None):
        """The run-time element of this bearing (a `jaxgear.bearing.AbstractBearing`).

        Called by `jaxgear.build` with the global DOFs of the journal node and of the bore
        node (None: rigid ground). Every concrete bearing type defines it.
        """
        raise NotImplementedError(f"{type(self).__name__}: a bearing type must define "
                                  "element(shaft_dofs=..., casing_dofs=...)")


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
            _err(self, "d_inner", self.d_inner, "must be smaller than {d_outer}",
                 d_outer=(self.d_outer, "mm"))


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
    """A condensation node of a shaft (docs/shafts.md), at an axial position."""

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
    driven shaft's through the centre-distance point (docs/conventions.md). Axial positions
    `z` of disks and nodes are measured from the shaft start, which sits at body
    `z = z_start`.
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
        for i, n in enumerate(self.nodes):
            if n.z > total + 1e-12:
                _err(self, f"nodes[{i}].z", n.z, f"node {n.name!r} lies beyond the shaft end at {{end}}",
                     end=(total, "mm"))
        for i, d in enumerate(self.disks):
            if d.z > total + 1e-12:
                _err(self, f"disks[{i}].z", d.z, f"disk {d.name!r} lies beyond the shaft end at {{end}}",
                     end=(total, "mm"))

    @property
    def length(self) -> float:
        return sum(s.length for s in self.segments)

    def node(self, kind: str) -> Node:
        """The first node of `kind` (raises CaseError if there is none)."""
        for n in self.nodes:
            if n.kind == kind:
                return n
        raise CaseError(f"Shaft {self.name!r} has no condensation node of kind {kind!r}")


@dataclass(frozen=True)
class GearPair:
    """A parallel-axis involute gear pair (ISO 21771) and its mesh settings (docs/gear-mesh.md)."""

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
class Bearing(BearingSpec):
    """A linear bearing (``type = "linear"``): constant 6x6 stiffness and damping (docs/bearings.md).

    Stiffness and damping are diagonal in the body frame: radial (x and y), axial (z), tilting
    (θx, θy); θz is free (no torsional stiffness) unless `k_torsion` > 0.
    """

    type_name = "linear"

    k_radial: float = _f("N_per_m", "radial stiffness (x and y)")
    k_axial: float = _f("N_per_m", "axial stiffness (z); 0 = floating bearing")
    k_tilt: float = _f("Nm_per_rad", "tilting stiffness (θx and θy); 0 = self-aligning")
    k_torsion: float = _f("Nm_per_rad", "torsional stiffness (θz), normally 0", default=0.0)
    c_radial: float = _f("Ns_per_m", "radial damping", default=0.0)
    c_axial: float = _f("Ns_per_m", "axial damping", default=0.0)
    c_tilt: float = _f("Nms_per_rad", "tilting damping", default=0.0)

    def __post_init__(self):
        _coerce_floats(self)
        BearingSpec.__post_init__(self)
        _positive(self, "k_radial")
        # k_axial = 0 is a floating bearing (the shaft slides axially in it), k_tilt = 0 a
        # self-aligning one: the normal locating/floating arrangement.
        _nonneg(self, "k_axial", "k_tilt", "k_torsion", "c_radial", "c_axial", "c_tilt")

    def element(self, *, shaft_dofs, casing_dofs):
        """A :class:`jaxgear.bearing.LinearBearing` with this stiffness and damping."""
        import jax.numpy as jnp

        from .bearing import LinearBearing

        k = jnp.array([self.k_radial, self.k_radial, self.k_axial, self.k_tilt, self.k_tilt,
                       self.k_torsion])
        c = jnp.array([self.c_radial, self.c_radial, self.c_axial, self.c_tilt, self.c_tilt, 0.0])
        return LinearBearing(name=self.name, k=k, c=c, shaft_dofs=shaft_dofs,
                             casing_dofs=casing_dofs)


@dataclass(frozen=True)
class RollingBearingSpec(BearingSpec):
    """Abstract rolling-element bearing: per-element Hertz contact (docs/bearings.md).

    Concrete types: :class:`BallBearing` (``"ball"``) and :class:`RollerBearing`
    (``"roller"``). Give a catalogue `designation` (``"6205"``, ``"NU205"``; the catalogue
    is `jaxgear.bearing_catalogue`), the geometry, or both: a field left at 0 takes the
    catalogue value, a field given overrides it.
    """

    #: 'ball' or 'roller' (set by the concrete types)
    kind: ClassVar[str] = ""

    designation: str = _f(doc="catalogue designation ('' = give the geometry)", default="")
    clearance: float = _f("um", "radial internal clearance (ISO 5753-1: the total radial "
                          "play, twice the per-side clearance); negative = preload",
                          default=0.0)
    n_elements: int = _f(doc="number of rolling elements Z (0 = catalogue)", default=0)
    element_diameter: float = _f("mm", "ball or roller diameter D_w (0 = catalogue)",
                                 default=0.0)
    pitch_diameter: float = _f("mm", "pitch diameter d_m (0 = catalogue)", default=0.0)
    dynamic_load_rating: float = _f("kN", "basic dynamic load rating C (0 = catalogue)",
                                    default=0.0)
    static_load_rating: float = _f("kN", "basic static load rating C0 (0 = catalogue)",
                                   default=0.0)
    E: float = _f("GPa", "Young's modulus of rings and elements", default=208e9)
    nu: float = _f(None, "Poisson's ratio of rings and elements", default=0.3)
    smoothing: float = _f("um", "width of the smoothed contact loss", default=0.05e-6)
    damping_time: float = _f("s", "contact damping = this x the contact's tangent stiffness",
                             default=1e-5)
    reference_load: float = _f("kN", "load of the folded linearisation (0 = 5 % of C)",
                               default=0.0)
    psi0: float = _f("deg", "angle of element 0 at t = 0 (from body +x towards +y)",
                     default=0.0)
    residual_stiffness: float = _f(None, "stiffness in parallel with the contacts, as a "
                                   "fraction of the reference linearisation (holds the "
                                   "journal in the clearance)", default=1e-4)

    def __post_init__(self):
        _coerce_floats(self)
        BearingSpec.__post_init__(self)
        g = self.resolved()
        for n in ("element_diameter", "pitch_diameter", "dynamic_load_rating",
                  "static_load_rating"):
            v = g[n]
            if not (math.isfinite(v) and v > 0):
                extra = "" if self.designation else " (or give a catalogue designation)"
                _err(self, n, getattr(self, n), f"must be a finite number > 0{extra}")
        for n in ("element_diameter", "pitch_diameter", "dynamic_load_rating",
                  "static_load_rating", "E", "smoothing", "damping_time", "reference_load",
                  "residual_stiffness"):
            v = getattr(self, n)
            if not (isinstance(v, float) and math.isfinite(v) and v >= 0):
                _err(self, n, v, "must be a finite number >= 0")
        _positive(self, "E", "smoothing")
        _finite(self, "clearance", "psi0")
        if not (isinstance(self.nu, float) and 0.0 < self.nu < 0.5):
            _err(self, "nu", self.nu, "Poisson's ratio must be in (0, 0.5)")
        z = g["n_elements"]
        if not (isinstance(z, int) and not isinstance(z, bool) and z >= 3):
            _err(self, "n_elements", self.n_elements, "must be an integer >= 3")
        D, dm = g["element_diameter"], g["pitch_diameter"]
        if not D < 0.5 * dm:
            _err(self, "element_diameter", D, "must be below half the {pitch_diameter}",
                 pitch_diameter=(dm, "mm"))
        if z * D >= math.pi * dm:
            _err(self, "n_elements", z, f"{z} elements of D_w = {D * 1e3:.4g} mm do not fit the "
                 f"pitch circle (Z D_w must be < pi d_m = {math.pi * dm * 1e3:.4g} mm)")
        if abs(g["clearance"]) >= 0.5 * D:
            _err(self, "clearance", self.clearance, "|clearance| must be far below the element "
                 "diameter")

    def resolved(self) -> dict[str, Any]:
        """The geometry with the catalogue filled in (SI): every field, plus `C`, `C0`, `f0`."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        cat: dict[str, Any] = {}
        if self.designation:
            from .bearing_catalogue import lookup

            try:
                cat = lookup(self.designation)
            except KeyError as e:
                _err(self, "designation", self.designation, str(e.args[0]))
            if cat["kind"] != self.kind:
                _err(self, "designation", self.designation,
                     f"is a {cat['kind']} bearing, not a {self.kind} bearing")
        pairs = {"n_elements": "Z", "element_diameter": "Dw", "pitch_diameter": "dm",
                 "dynamic_load_rating": "C", "static_load_rating": "C0", "length": "Lw"}
        for n, k in pairs.items():
            if n in out and not out[n] and k in cat:
                out[n] = cat[k]
        out["f0"] = cat.get("f0", 0.0)
        out["C"], out["C0"] = out["dynamic_load_rating"], out["static_load_rating"]
        return out

    def _element_arrays(self, g: dict) -> dict:
        raise NotImplementedError

    def element(self, *, shaft_dofs, casing_dofs):
        """A :class:`jaxgear.rolling.RollingBearing` (its folded linearisation at the
        reference load, :func:`jaxgear.rolling.reference_linearisation`)."""
        import jax.numpy as jnp
        import numpy as np

        from .rolling import RollingBearing, reference_linearisation

        g = self.resolved()
        a = lambda v: jnp.asarray(float(v))
        kw = {"kind": self.kind, "n_elements": int(g["n_elements"]),
              "pitch_diameter": a(g["pitch_diameter"]),
              "element_diameter": a(g["element_diameter"]),
              "clearance": a(0.5 * g["clearance"]), "E_eff": a(self.E / (1.0 - self.nu**2)),
              "smoothing": a(self.smoothing), "damping_time": a(self.damping_time),
              "cage_speed": a(0.0), "psi0": a(self.psi0), "C": a(g["C"]), "C0": a(g["C0"]),
              "shaft_speed": a(0.0), "K_fold": jnp.zeros((6, 6)), "C_fold": jnp.zeros((6, 6)),
              "K_n": a(0.0), "K_res": jnp.zeros(6)}
        kw.update(self._element_arrays(g))
        load = self.reference_load or 0.05 * g["C"]
        ref = RollingBearing(name="reference", shaft_dofs=tuple(range(6)), casing_dofs=None,
                             **kw).with_geometry()
        K, C = reference_linearisation(ref, load)
        K_res = self.residual_stiffness * np.diag(K)
        kw.update(K_fold=jnp.asarray(K + np.diag(K_res)), C_fold=jnp.asarray(C), K_n=ref.K_n,
                  K_res=jnp.asarray(K_res))
        return RollingBearing(name=self.name, shaft_dofs=shaft_dofs, casing_dofs=casing_dofs,
                              **kw)


@dataclass(frozen=True)
class BallBearing(RollingBearingSpec):
    """A ball bearing (``type = "ball"``): deep-groove (contact angle 0) or angular-contact.

    Load–deflection exponent 3/2, the contact constant from the raceway osculations and the
    materials (Hertz point contact). Catalogue: the 62xx and 63xx deep-groove series.
    """

    type_name = "ball"
    kind = "ball"

    osculation_inner: float = _f(None, "inner groove radius / D_w", default=0.52)
    osculation_outer: float = _f(None, "outer groove radius / D_w", default=0.53)
    contact_angle: float = _f("deg", "mounted contact angle alpha_0 (0: deep-groove)",
                              default=0.0)
    f0: float = _f(None, "ISO 281 factor f0 (0 = catalogue, else 13)", default=0.0)

    def __post_init__(self):
        RollingBearingSpec.__post_init__(self)
        for n in ("osculation_inner", "osculation_outer"):
            v = getattr(self, n)
            if not (isinstance(v, float) and 0.5 < v < 1.0):
                _err(self, n, v, "groove osculation must be in (0.5, 1)")
        if not (isinstance(self.contact_angle, float) and 0.0 <= self.contact_angle
                < math.radians(60)):
            _err(self, "contact_angle", self.contact_angle, "must be in [0, 60) deg")
        _nonneg(self, "f0")

    def resolved(self) -> dict[str, Any]:
        out = RollingBearingSpec.resolved(self)
        out["f0"] = self.f0 or out["f0"] or 13.0
        return out

    def _element_arrays(self, g):
        import jax.numpy as jnp

        return {"n_slices": 1, "flanged": False, "length": jnp.asarray(0.0),
                    "contact_angle": jnp.asarray(self.contact_angle),
                    "osculation_inner": jnp.asarray(self.osculation_inner),
                    "osculation_outer": jnp.asarray(self.osculation_outer),
                    "f0": jnp.asarray(float(g["f0"]))}


@dataclass(frozen=True)
class RollerBearing(RollingBearingSpec):
    """A cylindrical roller bearing (``type = "roller"``): line contact, exponent 10/9.

    Without flanges (NU, the default) it carries no axial load; `flanged = true` (NUP) adds
    an axial roller-end/flange contact. Tilt is resisted through `n_slices` slices along
    each roller. Catalogue: the NU 2xx series.
    """

    type_name = "roller"
    kind = "roller"

    length: float = _f("mm", "effective roller length L_we (0 = catalogue)", default=0.0)
    flanged: bool = _f(doc="flanges on both rings (NUP: axial load); false = NU",
                       default=False)
    n_slices: int = _f(doc="slices along each roller (tilt)", default=5)

    def __post_init__(self):
        RollingBearingSpec.__post_init__(self)
        g = self.resolved()
        if not (math.isfinite(g["length"]) and g["length"] > 0):
            _err(self, "length", self.length, "must be a finite number > 0 (or give a "
                 "catalogue designation)")
        if not isinstance(self.flanged, bool):
            _err(self, "flanged", self.flanged, "must be true or false")
        if not (isinstance(self.n_slices, int) and not isinstance(self.n_slices, bool)
                and self.n_slices >= 1):
            _err(self, "n_slices", self.n_slices, "must be an integer >= 1")

    def _element_arrays(self, g):
        import jax.numpy as jnp

        z = jnp.asarray(0.0)
        return {"n_slices": self.n_slices, "flanged": self.flanged,
                    "length": jnp.asarray(float(g["length"])), "contact_angle": z,
                    "osculation_inner": jnp.asarray(0.52), "osculation_outer": jnp.asarray(0.53),
                    "f0": z}


@dataclass(frozen=True)
class BoxCasing(CasingSpec):
    """A parametric hollow box casing meshed with solid elements (``type = "box"``).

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

    type_name = "box"
    type_aliases = ("BoxCasing",)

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

    def check_bearings(self, bearings: tuple[BearingSpec, ...]) -> None:
        """One bore radius per bearing."""
        if len(self.bore_radii) != len(bearings):
            _err(self, "bore_radii", self.bore_radii,
                 f"needs {len(bearings)} radii (one per bearing)")


@dataclass(frozen=True)
class MatrixCasing(CasingSpec):
    """An already-reduced casing: K and M (Matrix Market) at named 6-DOF nodes (``type = "matrix"``)."""

    K_path: str = _f(doc="Matrix Market file of the reduced stiffness")
    M_path: str = _f(doc="Matrix Market file of the reduced mass")
    node_names: tuple[str, ...] = _f(doc="node names in matrix order")
    node_kinds: tuple[str, ...] = _f(doc="node kinds ('bearing', 'measurement')")
    node_positions: tuple[float, ...] = _f("mm", "node positions, flattened (x, y, z) per node")

    type_name = "matrix"
    type_aliases = ("MatrixCasing",)

    def check_bearings(self, bearings: tuple[BearingSpec, ...]) -> None:
        """Every bearing's `casing_node` is one of the matrix nodes."""
        for b in bearings:
            if b.casing_node not in self.node_names:
                _err(self, "node_names", self.node_names,
                     f"has no node {b.casing_node!r} for bearing {b.name!r}")

    def __post_init__(self):
        _coerce_floats(self)
        if len(self.node_kinds) != len(self.node_names):
            _err(self, "node_kinds", self.node_kinds, "needs one kind per node name")
        if len(self.node_positions) != 3 * len(self.node_names):
            _err(self, "node_positions", self.node_positions, "needs 3 values per node")
        for i, k in enumerate(self.node_kinds):
            if k not in NODE_KINDS:
                _err(self, f"node_kinds[{i}]", k, f"unknown node kind; expected one of {NODE_KINDS}")


@dataclass(frozen=True)
class MeshCasing(CasingSpec):
    """A user casing mesh (any format meshio reads) with named node sets (``type = "mesh"``)."""

    path: str = _f(doc="mesh file")
    bore_node_sets: tuple[str, ...] = _f(doc="node-set name per bearing bore, in bearing order")
    measurement_node_set: str = _f(doc="node set of the accelerometer")
    fixed_node_set: str = _f(doc="node set fixed to the airframe (mounting feet)")
    material: Material = _f(doc="casing material",
                            default_factory=lambda: Material("aluminium", 71e9, 0.33, 2800.0))

    type_name = "mesh"
    type_aliases = ("MeshCasing",)

    def check_bearings(self, bearings: tuple[BearingSpec, ...]) -> None:
        """One bore node set per bearing."""
        if len(self.bore_node_sets) != len(bearings):
            _err(self, "bore_node_sets", self.bore_node_sets,
                 f"needs {len(bearings)} node sets (one per bearing)")


@dataclass(frozen=True)
class RigidCasing(CasingSpec):
    """No casing FE: every bearing joins its shaft to rigid ground (``type = "rigid"``).

    For quick studies of the shafts and the mesh alone. Each bearing's `casing_node` is then
    only a label; there is no casing measurement point.
    """

    type_name = "rigid"


@dataclass(frozen=True)
class Operating:
    """The operating point: input speed and power, and the driven machine (docs/equations.md).

    The input torque `P / Ω_in` is applied at the driving shaft's power input node. The driven
    machine is a torsional coupling of stiffness `load_stiffness` from the power output node to
    the body; its static twist carries the load torque, so the mean mesh force carries the
    transmitted torque and the drivetrain has no free rigid-body rotation (docs/equations.md).

    `load_factor` is the overload of the case's default maneuver, level flight, in units of
    g0 along body x, y and z: the body accelerates by `load_factor` on top of steady 1 g
    flight, with gravity (1 g along body −y) always included. So `(0, 0, 0)` ("0 g") is 1 g
    level flight, and the reference study's overload of `n` g is `(n, 0, 0)`, along body x
    (docs/conventions.md, docs/maneuvers.md). In SI it is an acceleration, m/s².
    """

    speed: float = _f("rpm", "input (driving shaft) speed, positive about +z")
    power: float = _f("kW", "transmitted power")
    load_stiffness: float = _f("Nm_per_rad", "torsional stiffness of the load coupling", default=2e4)
    load_damping_ratio: float = _f(None, "damping ratio of the load coupling mode", default=0.1)
    load_factor: tuple[float, ...] = _f(
        "g", "overload of the default level-flight maneuver along body (x, y, z); "
        "(0, 0, 0) = 1 g level flight, gravity included (docs/conventions.md)",
        default=(0.0, 0.0, 0.0))

    def __post_init__(self):
        _coerce_floats(self)
        _positive(self, "speed", "load_stiffness")
        _nonneg(self, "power", "load_damping_ratio")
        if len(self.load_factor) != 3:
            _err(self, "load_factor", self.load_factor,
                 f"needs 3 values (body x, y, z), got {len(self.load_factor)}")
        _finite(self, "load_factor")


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
    """A complete gearbox case: shafts, gear pair, bearings, casing, operating point, settings."""

    name: str = _f(doc="case name")
    driving_shaft: Shaft = _f(doc="driving gear shaft (pinion)")
    driven_shaft: Shaft = _f(doc="driven gear shaft (wheel)")
    gear_pair: GearPair = _f(doc="the gear pair")
    bearings: tuple[BearingSpec, ...] = _f(
        doc="bearings, any number per shaft; numbered 1, 2, ... in this order in outputs")
    casing: CasingSpec = _f(doc="casing")
    operating: Operating = _f(doc="operating point")
    settings: Settings = _f(doc="solver and output settings", default_factory=Settings)
    description: str = _f(doc="free text: where each parameter comes from", default="")

    def __post_init__(self):
        if isinstance(self.bearings, list):
            object.__setattr__(self, "bearings", tuple(self.bearings))
        if len(self.bearings) == 0:
            _err(self, "bearings", self.bearings, "a case needs at least one bearing")
        names = [b.name for b in self.bearings]
        if len(set(names)) != len(names):
            _err(self, "bearings", names, "bearing names must be unique")
        for i, b in enumerate(self.bearings):
            if b.shaft not in ("driving", "driven"):
                _err(self, f"bearings[{i}].shaft", b.shaft, "expected 'driving' or 'driven'")
        for which in ("driving", "driven"):
            if not any(b.shaft == which for b in self.bearings):
                _err(self, "bearings", names,
                     f"no bearing holds the {which} shaft; every shaft needs at least one")
        for i, b in enumerate(self.bearings):
            shaft = self.driving_shaft if b.shaft == "driving" else self.driven_shaft
            if b.shaft_node not in [n.name for n in shaft.nodes]:
                _err(self, f"bearings[{i}].shaft_node", b.shaft_node,
                     f"no such node on shaft {shaft.name!r}; nodes are {[n.name for n in shaft.nodes]}")
        for attr, kinds in (("driving_shaft", ("gear_mesh", "power_input")),
                            ("driven_shaft", ("gear_mesh", "power_output"))):
            have = [n.kind for n in getattr(self, attr).nodes]
            for k in kinds:
                if k not in have:
                    _err(self, f"{attr}.nodes", [n.name for n in getattr(self, attr).nodes],
                         f"no condensation node of kind {k!r}; the {attr.split('_')[0]} shaft "
                         f"needs one")
        try:
            self.casing.check_bearings(self.bearings)
        except CaseError as e:
            raise e.within(Case, "casing") from None
