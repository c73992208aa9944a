"""jaxgear: differentiable gear transmission dynamics under aircraft maneuvers.

The public API (docs/index.md):

    case = jg.cases.agb();  model = jg.build(case)
    res = jg.simulate(model, jg.LevelFlight(accel=50 * jg.G0))
    out = jg.summarize(res);  sw = jg.sweep(model, accel_g=jnp.linspace(-50, 50, 11))

The public names are imported on first use (PEP 562 module `__getattr__` over the explicit
table below), so that `import jaxgear` and `jaxgear --version` do not import JAX. Add a public
name by adding one line to `_EXPORTS` (and to the `TYPE_CHECKING` block for type checkers).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> the module (relative to jaxgear) that defines it
_EXPORTS: dict[str, str] = {
    "LinearBearing": ".bearing",
    "Bearing": ".case",
    "BoxCasing": ".case",
    "Case": ".case",
    "CaseError": ".case",
    "Disk": ".case",
    "GearPair": ".case",
    "Material": ".case",
    "MatrixCasing": ".case",
    "MeshCasing": ".case",
    "Node": ".case",
    "Operating": ".case",
    "Settings": ".case",
    "Shaft": ".case",
    "ShaftSegment": ".case",
    "load_case": ".case",
    "save_case": ".case",
    "Gearbox": ".gearbox",
    "build": ".gearbox",
    "AbstractManeuver": ".maneuver",
    "GeneralManeuver": ".maneuver",
    "LevelFlight": ".maneuver",
    "RotatingBase": ".maneuver",
    "SUMMARY_NAMES": ".metrics",
    "summarize": ".metrics",
    "JaxgearWarning": ".metrics",
    "SampleRateWarning": ".metrics",
    "Response": ".solve",
    "simulate": ".solve",
    "static_equilibrium": ".solve",
    "ReducedSubstructure": ".substructure",
    "Sweep": ".sweep",
    "sweep": ".sweep",
    "sweep_parameter": ".sweep",
    "G0": ".units",
    "Sensitivities": ".sensitivity",
    "envelope_sensitivities": ".sensitivity",
    "sensitivities": ".sensitivity",
    "BoundedDesign": ".design",
    "EnvelopeObjective": ".design",
    "optimize": ".design",
    "enable_compilation_cache": ".io",
}

# subpackages and modules reachable as attributes (`jg.cases.agb()`, `jg.metrics`, ...)
_SUBMODULES = ("cases", "case", "metrics", "io", "plot", "units", "solve", "sweep", "gearbox",
               "maneuver", "bearing", "sensitivity", "design", "substructure", "fe", "gear")

__all__ = sorted([*_EXPORTS, "cases", "__version__"])


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'jaxgear' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})


if TYPE_CHECKING:  # what the table above provides, for type checkers and IDEs
    from . import cases as cases
    from .bearing import LinearBearing as LinearBearing
    from .case import (
        Bearing as Bearing,
        BoxCasing as BoxCasing,
        Case as Case,
        CaseError as CaseError,
        Disk as Disk,
        GearPair as GearPair,
        Material as Material,
        MatrixCasing as MatrixCasing,
        MeshCasing as MeshCasing,
        Node as Node,
        Operating as Operating,
        Settings as Settings,
        Shaft as Shaft,
        ShaftSegment as ShaftSegment,
        load_case as load_case,
        save_case as save_case,
    )
    from .design import (
        BoundedDesign as BoundedDesign,
        EnvelopeObjective as EnvelopeObjective,
        optimize as optimize,
    )
    from .gearbox import Gearbox as Gearbox, build as build
    from .io import enable_compilation_cache as enable_compilation_cache
    from .maneuver import (
        AbstractManeuver as AbstractManeuver,
        GeneralManeuver as GeneralManeuver,
        LevelFlight as LevelFlight,
        RotatingBase as RotatingBase,
    )
    from .metrics import (
        SUMMARY_NAMES as SUMMARY_NAMES,
        JaxgearWarning as JaxgearWarning,
        SampleRateWarning as SampleRateWarning,
        summarize as summarize,
    )
    from .sensitivity import (
        Sensitivities as Sensitivities,
        envelope_sensitivities as envelope_sensitivities,
        sensitivities as sensitivities,
    )
    from .solve import (
        Response as Response,
        simulate as simulate,
        static_equilibrium as static_equilibrium,
    )
    from .substructure import ReducedSubstructure as ReducedSubstructure
    from .sweep import Sweep as Sweep, sweep as sweep, sweep_parameter as sweep_parameter
    from .units import G0 as G0
