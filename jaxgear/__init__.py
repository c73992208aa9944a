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
import sys
import types
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# public name -> the module (relative to jaxgear) that defines it
_EXPORTS: dict[str, str] = {
    "AbstractBearing": ".bearing",
    "LinearBearing": ".bearing",
    "RESULTS": ".results",
    "result_message": ".results",
    "Bearing": ".case",
    "BallBearing": ".case",
    "RollerBearing": ".case",
    "RollingBearingSpec": ".case",
    "RollingBearing": ".rolling",
    "loaded_model": ".rolling",
    "life_metrics": ".life",
    "mission_life": ".life",
    "static_life": ".life",
    "BearingSpec": ".case",
    "CasingSpec": ".case",
    "RigidCasing": ".case",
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
    "load_case": ".casefile",
    "save_case": ".casefile",
    "Gearbox": ".gearbox",
    "build": "._build",
    "AbstractManeuver": ".maneuver",
    "GeneralManeuver": ".maneuver",
    "LevelFlight": ".maneuver",
    "RotatingBase": ".maneuver",
    "SUMMARY_NAMES": ".metrics",
    "summarize": ".metrics",
    "summary_names": ".metrics",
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
    "ShaftDesignObjective": ".design",
    "MetricLimit": ".design",
    "ShaftStress": ".design",
    "FrequencyMargin": ".design",
    "BearingLife": ".design",
    "AbstractConstraint": ".design",
    "DesignPoint": ".design",
    "enable_compilation_cache": ".io",
    "study": ".study",
    "open_study": ".study",
    "read_spec": ".study",
    "StudyResult": ".study",
    "Modes": ".modes",
    "modes": ".modes",
    "campbell": ".modes",
    "campbell_data": ".modes",
    "PeriodicLoad": ".maneuver",
    "SteadyState": ".steady",
    "SpeedSweep": ".steady",
    "steady_state": ".steady",
    "speed_sweep": ".steady",
    "Train": ".train",
    "build_train": "._build",
    "load_train": ".casefile",
}

# subpackages and modules reachable as attributes (`jg.cases.agb()`, `jg.metrics`, ...)
_SUBMODULES = ("cases", "case", "casefile", "metrics", "io", "plot", "units", "solve", "sweep",
               "gearbox", "maneuver", "bearing", "sensitivity", "design", "substructure", "fe",
               "gear", "results", "study", "sampling", "modes", "steady", "geometry",
               "train")

__all__ = [
    "G0",
    "RESULTS",
    "SUMMARY_NAMES",
    "AbstractBearing",
    "AbstractConstraint",
    "AbstractManeuver",
    "BallBearing",
    "Bearing",
    "BearingLife",
    "BearingSpec",
    "BoundedDesign",
    "BoxCasing",
    "Case",
    "CaseError",
    "CasingSpec",
    "DesignPoint",
    "Disk",
    "EnvelopeObjective",
    "FrequencyMargin",
    "GearPair",
    "Gearbox",
    "GeneralManeuver",
    "JaxgearWarning",
    "LevelFlight",
    "LinearBearing",
    "Material",
    "MatrixCasing",
    "MeshCasing",
    "MetricLimit",
    "Modes",
    "Node",
    "Operating",
    "PeriodicLoad",
    "ReducedSubstructure",
    "Response",
    "RigidCasing",
    "RollerBearing",
    "RollingBearing",
    "RollingBearingSpec",
    "RotatingBase",
    "SampleRateWarning",
    "Sensitivities",
    "Settings",
    "Shaft",
    "ShaftDesignObjective",
    "ShaftSegment",
    "ShaftStress",
    "SpeedSweep",
    "SteadyState",
    "StudyResult",
    "Sweep",
    "Train",
    "__version__",
    "build",
    "build_train",
    "campbell",
    "campbell_data",
    "cases",
    "enable_compilation_cache",
    "envelope_sensitivities",
    "life_metrics",
    "load_case",
    "load_train",
    "loaded_model",
    "mission_life",
    "modes",
    "open_study",
    "optimize",
    "read_spec",
    "result_message",
    "save_case",
    "sensitivities",
    "simulate",
    "speed_sweep",
    "static_equilibrium",
    "static_life",
    "steady_state",
    "study",
    "summarize",
    "summary_names",
    "sweep",
    "sweep_parameter",
]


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


class _Package(types.ModuleType):
    """The package module: a submodule named like a public function (`jaxgear.sweep`, the
    module of `jg.sweep`) does not replace the function when it is imported."""

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and name in _EXPORTS and hasattr(value, name):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


if TYPE_CHECKING:  # what the table above provides, for type checkers and IDEs
    from . import cases as cases
    from ._build import build as build
    from ._build import build_train as build_train
    from .bearing import AbstractBearing as AbstractBearing
    from .bearing import LinearBearing as LinearBearing
    from .case import BallBearing as BallBearing
    from .case import Bearing as Bearing
    from .case import BearingSpec as BearingSpec
    from .case import BoxCasing as BoxCasing
    from .case import Case as Case
    from .case import CaseError as CaseError
    from .case import CasingSpec as CasingSpec
    from .case import Disk as Disk
    from .case import GearPair as GearPair
    from .case import Material as Material
    from .case import MatrixCasing as MatrixCasing
    from .case import MeshCasing as MeshCasing
    from .case import Node as Node
    from .case import Operating as Operating
    from .case import RigidCasing as RigidCasing
    from .case import RollerBearing as RollerBearing
    from .case import RollingBearingSpec as RollingBearingSpec
    from .case import Settings as Settings
    from .case import Shaft as Shaft
    from .case import ShaftSegment as ShaftSegment
    from .casefile import load_case as load_case
    from .casefile import load_train as load_train
    from .casefile import save_case as save_case
    from .design import AbstractConstraint as AbstractConstraint
    from .design import BearingLife as BearingLife
    from .design import BoundedDesign as BoundedDesign
    from .design import DesignPoint as DesignPoint
    from .design import EnvelopeObjective as EnvelopeObjective
    from .design import FrequencyMargin as FrequencyMargin
    from .design import MetricLimit as MetricLimit
    from .design import ShaftDesignObjective as ShaftDesignObjective
    from .design import ShaftStress as ShaftStress
    from .design import optimize as optimize
    from .gearbox import Gearbox as Gearbox
    from .io import enable_compilation_cache as enable_compilation_cache
    from .life import life_metrics as life_metrics
    from .life import mission_life as mission_life
    from .life import static_life as static_life
    from .maneuver import AbstractManeuver as AbstractManeuver
    from .maneuver import GeneralManeuver as GeneralManeuver
    from .maneuver import LevelFlight as LevelFlight
    from .maneuver import PeriodicLoad as PeriodicLoad
    from .maneuver import RotatingBase as RotatingBase
    from .metrics import SUMMARY_NAMES as SUMMARY_NAMES
    from .metrics import JaxgearWarning as JaxgearWarning
    from .metrics import SampleRateWarning as SampleRateWarning
    from .metrics import summarize as summarize
    from .metrics import summary_names as summary_names
    from .modes import Modes as Modes
    from .modes import campbell as campbell
    from .modes import campbell_data as campbell_data
    from .modes import modes as modes
    from .results import RESULTS as RESULTS
    from .results import result_message as result_message
    from .rolling import RollingBearing as RollingBearing
    from .rolling import loaded_model as loaded_model
    from .sensitivity import Sensitivities as Sensitivities
    from .sensitivity import envelope_sensitivities as envelope_sensitivities
    from .sensitivity import sensitivities as sensitivities
    from .solve import Response as Response
    from .solve import simulate as simulate
    from .solve import static_equilibrium as static_equilibrium
    from .steady import SpeedSweep as SpeedSweep
    from .steady import SteadyState as SteadyState
    from .steady import speed_sweep as speed_sweep
    from .steady import steady_state as steady_state
    from .study import StudyResult as StudyResult
    from .study import open_study as open_study
    from .study import read_spec as read_spec
    from .study import study as study
    from .substructure import ReducedSubstructure as ReducedSubstructure
    from .sweep import Sweep as Sweep
    from .sweep import sweep as sweep
    from .sweep import sweep_parameter as sweep_parameter
    from .train import Train as Train
    from .units import G0 as G0
