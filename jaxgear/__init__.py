"""jaxgear: differentiable gear transmission dynamics under aircraft maneuvers.

The public API (DESIGN.md):

    case = jg.cases.agb();  model = jg.build(case)
    res = jg.simulate(model, jg.LevelFlight(accel=50 * jg.G0))
    out = jg.summarize(res);  sw = jg.sweep(model, accel_g=jnp.linspace(-50, 50, 11))
"""

from . import cases as cases
from .bearing import AbstractBearing as AbstractBearing, LinearBearing as LinearBearing
from .case import (
    Bearing as Bearing,
    BearingSpec as BearingSpec,
    BoxCasing as BoxCasing,
    Case as Case,
    CaseError as CaseError,
    CasingSpec as CasingSpec,
    Disk as Disk,
    GearPair as GearPair,
    Material as Material,
    MatrixCasing as MatrixCasing,
    MeshCasing as MeshCasing,
    Node as Node,
    Operating as Operating,
    RigidCasing as RigidCasing,
    Settings as Settings,
    Shaft as Shaft,
    ShaftSegment as ShaftSegment,
)
from .casefile import load_case as load_case, save_case as save_case
from ._build import build as build
from .gearbox import Gearbox as Gearbox
from .maneuver import (
    AbstractManeuver as AbstractManeuver,
    GeneralManeuver as GeneralManeuver,
    LevelFlight as LevelFlight,
    RotatingBase as RotatingBase,
)
from .metrics import SUMMARY_NAMES as SUMMARY_NAMES, summarize as summarize
from .results import RESULTS as RESULTS, result_message as result_message
from .solve import Response as Response, simulate as simulate, static_equilibrium as static_equilibrium
from .substructure import ReducedSubstructure as ReducedSubstructure
from .sweep import Sweep as Sweep, sweep as sweep, sweep_parameter as sweep_parameter
from .units import G0 as G0

__version__ = "0.1.0"
from .sensitivity import (
    Sensitivities as Sensitivities,
    envelope_sensitivities as envelope_sensitivities,
    sensitivities as sensitivities,
)
from .design import (
    BoundedDesign as BoundedDesign,
    EnvelopeObjective as EnvelopeObjective,
    optimize as optimize,
)
