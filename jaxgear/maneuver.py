"""Base motion of the gearbox body frame: the non-inertial frame of docs/maneuvers.md.

A maneuver gives, at time `t`, three body-frame vectors:

- `a_eff(t) = r̈_o(t) − g(t)`: the inertial acceleration of the body-frame origin minus gravity
  (m/s²). By d'Alembert a mass `m` at the origin feels the load `−m a_eff`. In level flight
  with gravity `−G0 ŷ`, `a_eff = (a_e, G0, 0)`;
- `omega(t)`: angular velocity Ω of the body frame (rad/s);
- `omega_dot(t)`: its angular acceleration Ω̇ (rad/s²).

`jaxgear.gearbox` turns these into the inertial loads `−L [a_eff; Ω̇]` (translation and Euler
term, exact with the condensed consistent mass), the centripetal load of the undeformed
positions, the u-dependent centripetal/Euler stiffness, the Coriolis damping, and the
gyroscopic moments of the spinning shafts (docs/maneuvers.md).

Every magnitude is a JAX array field, so overloads and arm speeds can be differentiated and
swept with `jax.vmap`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .units import G0, RPM

__all__ = [
    "G0",
    "AbstractManeuver",
    "GeneralManeuver",
    "LevelFlight",
    "PeriodicLoad",
    "RotatingBase",
]


def _gravity_body(g: Float[Array, ""]) -> Float[Array, " 3"]:
    return jnp.stack([jnp.zeros_like(g), -g, jnp.zeros_like(g)])


class AbstractManeuver(eqx.Module):
    """How the airframe (the body frame) moves.

    `rotating` (a class attribute, static) says whether the body frame may rotate; when it is
    False the solver skips the rotating-frame terms, which are then exactly zero.
    `steady` (static) says that a_eff, Ω and Ω̇ do not depend on time; the solver then folds
    the base loads (the rotating-frame terms are affine in the state) into its constant
    operators once per solve instead of forming them at every right-hand-side evaluation.
    """

    rotating: ClassVar[bool] = True
    steady: ClassVar[bool] = False
    #: the maneuver adds a periodic external load (:class:`PeriodicLoad`)
    forced: ClassVar[bool] = False

    @abc.abstractmethod
    def a_eff(self, t: Float[ArrayLike, ""]) -> Float[Array, " 3"]:
        """Origin acceleration minus gravity, body frame, m/s²."""

    @abc.abstractmethod
    def omega(self, t: Float[ArrayLike, ""]) -> Float[Array, " 3"]:
        """Body-frame angular velocity, rad/s."""

    @abc.abstractmethod
    def omega_dot(self, t: Float[ArrayLike, ""]) -> Float[Array, " 3"]:
        """Body-frame angular acceleration, rad/s²."""


class LevelFlight(AbstractManeuver):
    """Overload level flight: acceleration `accel` plus gravity along −y.

    $a_{eff} = a_e\\,s(t) + (0,\\ g,\\ 0)$, $Ω = 0$ (docs/maneuvers.md#level-flight-with-overload), with $a_e$
    along body x (a scalar `accel`) or any body-frame vector (the load-factor vector, a
    3-vector `accel`).

    **Arguments:**

    - `accel`: overload acceleration, m/s²: a scalar along body x (e.g. `50 * jg.G0`) or a
      body-frame 3-vector `(a_x, a_y, a_z)`.
    - `gravity`: magnitude of gravity, m/s² (default G0; 0 to switch gravity off).
    - `profile`: optional time profile `s(t)` multiplying `accel`; `None` for a constant
      overload. An equinox Module (or a `jax.tree_util.Partial`) whose array fields are
      parameters: they are leaves of the maneuver, so they can be differentiated and swept.
      A plain function is held as it is (no parameters).
    """

    accel: Float[Array, "*three"]
    gravity: Float[Array, ""]
    profile: Callable | None
    rotating: ClassVar[bool] = False

    def __init__(self, accel: Float[ArrayLike, "*three"] = 0.0, *,
                 gravity: Float[ArrayLike, ""] = G0, profile: Callable | None = None):
        self.accel = jnp.asarray(accel, dtype=float)
        self.gravity = jnp.asarray(gravity, dtype=float)
        self.profile = profile

    def __check_init__(self):
        # shapes are known under tracing too, so this check also runs inside jit/vmap
        if jnp.shape(self.accel) not in ((), (3,)):
            raise ValueError(f"LevelFlight: accel has shape {jnp.shape(self.accel)}; expected a "
                             "scalar (along body x) or a body-frame 3-vector, m/s^2")
        if jnp.shape(self.gravity) != ():
            raise ValueError(f"LevelFlight: gravity has shape {jnp.shape(self.gravity)}; "
                             "expected a scalar, m/s^2")

    def a_eff(self, t):
        s = 1.0 if self.profile is None else self.profile(t)
        if jnp.ndim(self.accel) == 0:
            ax = self.accel * s
            return jnp.stack([ax, self.gravity + 0.0 * ax, 0.0 * ax])
        a = self.accel * s
        return a + jnp.stack([0.0 * self.gravity, self.gravity, 0.0 * self.gravity])

    def omega(self, t):
        return jnp.zeros(3)

    def omega_dot(self, t):
        return jnp.zeros(3)


class RotatingBase(AbstractManeuver):
    """The gearbox on a centrifuge arm (docs/maneuvers.md#rotating-base-centrifuge).

    The arm turns at `speed` about an axis parallel to body y through the point
    `(−radius, 0, 0)`: body x points outward along the arm, so the gearbox feels the
    centrifugal load `Ω² R` along +x (the origin's inertial acceleration is `−Ω² R x̂`), plus
    gravity along −y. The centripetal term of the positions away from the origin, the Coriolis
    term and the gyroscopic moments are added by the gearbox from `omega`.

    **Arguments:**

    - `radius`: arm radius R to the body-frame origin, m.
    - `speed_rpm`: arm speed, r/min (converted to `speed`, rad/s). Give `speed` instead for SI.
    - `gravity`: magnitude of gravity, m/s².
    """

    steady: ClassVar[bool] = True  # constant arm speed: a_eff, Ω constant, Ω̇ = 0

    radius: Float[Array, ""]
    speed: Float[Array, ""]
    gravity: Float[Array, ""]

    def __init__(self, radius: Float[ArrayLike, ""], speed_rpm: Float[ArrayLike, ""] | None = None,
                 *, speed: Float[ArrayLike, ""] | None = None, gravity: Float[ArrayLike, ""] = G0):
        if (speed_rpm is None) == (speed is None):
            raise ValueError("RotatingBase: give exactly one of speed_rpm (r/min) or speed (rad/s)")
        self.radius = jnp.asarray(radius, dtype=float)
        self.speed = (jnp.asarray(speed_rpm, dtype=float) * RPM if speed is None
                      else jnp.asarray(speed, dtype=float))
        self.gravity = jnp.asarray(gravity, dtype=float)

    def __check_init__(self):
        for name in ("radius", "speed", "gravity"):
            v = getattr(self, name)
            if isinstance(v, jax.core.Tracer):
                continue  # traced (inside jit/vmap): nothing concrete to check
            v = np.asarray(v)
            if v.ndim == 0 and not np.isfinite(v):
                raise ValueError(f"RotatingBase: {name}={float(v)!r} must be finite")
        r = self.radius
        if not isinstance(r, jax.core.Tracer) and np.asarray(r).ndim == 0 and float(r) < 0.0:
            raise ValueError(f"RotatingBase: radius={float(r)!r} m must be >= 0")

    @property
    def centrifugal_acceleration(self) -> Float[Array, ""]:
        """Ω² R, m/s² (the load felt at the origin along +x)."""
        return self.speed**2 * self.radius

    def a_eff(self, t):
        a = self.centrifugal_acceleration
        return jnp.stack([-a, self.gravity + 0.0 * a, 0.0 * a])

    def omega(self, t):
        return jnp.stack([0.0 * self.speed, self.speed, 0.0 * self.speed])

    def omega_dot(self, t):
        return jnp.zeros(3)


class GeneralManeuver(AbstractManeuver):
    """A general base motion from user functions of time (docs/maneuvers.md#general-maneuvers).

    **Arguments:**

    - `acceleration`: `t -> r̈_o(t)`, body-frame origin acceleration, m/s², shape `(3,)`.
    - `omega_fn`: `t -> Ω(t)`, rad/s, shape `(3,)`; default zero.
    - `omega_dot_fn`: `t -> Ω̇(t)`, rad/s², shape `(3,)`; default: the derivative of
      `omega_fn` by forward-mode differentiation.
    - `gravity_fn`: `t -> g(t)`, gravity in the body frame, m/s²; default `(0, −G0, 0)`.

    The functions should be pure JAX (equinox Modules or `jax.tree_util.Partial` if they carry
    parameters that must be differentiated).
    """

    acceleration: Callable
    omega_fn: Callable | None = None
    omega_dot_fn: Callable | None = None
    gravity_fn: Callable | None = None

    def a_eff(self, t):
        g = _gravity_body(jnp.asarray(G0)) if self.gravity_fn is None else self.gravity_fn(t)
        return jnp.asarray(self.acceleration(t)) - g

    def omega(self, t):
        return jnp.zeros(3) if self.omega_fn is None else jnp.asarray(self.omega_fn(t))

    def omega_dot(self, t):
        if self.omega_dot_fn is not None:
            return jnp.asarray(self.omega_dot_fn(t))
        if self.omega_fn is None:
            return jnp.zeros(3)
        import jax

        return jax.jvp(self.omega_fn, (jnp.asarray(t, dtype=float),), (jnp.ones((), dtype=float),))[1]


class PeriodicLoad(AbstractManeuver):
    r"""A maneuver plus a periodic external load on one node (docs/steady-state.md#periodic-external-loads).

    The load on the 6 DOFs of the model node `node` (`"power_input"` or `"power_output"`) is

    $$F(t) = A \cos(k\,|Ω_1|\,t + φ),$$

    with `A = amplitude` (6-vector: Fx, Fy, Fz in N, Mx, My, Mz in N·m, body frame), `k = order`
    the engine order (per revolution of the driving shaft, `|Ω_1|` its speed at solve time)
    and `φ = phase`. The default is an input torque ripple, `amplitude = (0, 0, 0, 0, 0, T_a)`
    at `"power_input"`. Its mean is zero, so the static equilibrium is that of `base`. The base
    motion (`a_eff`, `omega`, `omega_dot`) is that of `base`.

    **Arguments:**

    - `base`: the underlying maneuver (e.g. `LevelFlight()`).
    - `amplitude`: a scalar torque about +z, N·m (an input torque ripple), or a 6-vector.
    - `order`: engine order k (> 0), cycles per revolution of the driving shaft.
    - `phase`: φ, rad.
    - `node`: the node the load acts on (static): `"power_input"` or `"power_output"`.
    """

    base: AbstractManeuver
    amplitude: Float[Array, " 6"]
    order: Float[Array, ""]
    phase: Float[Array, ""]
    node: str = eqx.field(static=True)
    forced: ClassVar[bool] = True

    def __init__(self, base: AbstractManeuver, amplitude: Float[ArrayLike, "*six"], order: float,
                 *, phase: Float[ArrayLike, ""] = 0.0, node: str = "power_input"):
        if not isinstance(base, AbstractManeuver) or isinstance(base, PeriodicLoad):
            raise ValueError("PeriodicLoad: base must be a maneuver (LevelFlight, RotatingBase, "
                             "...), not another PeriodicLoad")
        a = jnp.asarray(amplitude, dtype=float)
        if a.ndim == 0:
            a = jnp.zeros(6).at[5].set(a)
        if a.shape != (6,):
            raise ValueError(f"PeriodicLoad: amplitude has shape {a.shape}; expected a scalar "
                             "torque about +z (N*m) or a 6-vector (N, N*m)")
        if node not in ("power_input", "power_output"):
            raise ValueError(f"PeriodicLoad: node={node!r}; expected 'power_input' or "
                             "'power_output'")
        o = jnp.asarray(order, dtype=float)
        if not isinstance(o, jax.core.Tracer) and not (np.isfinite(float(o)) and float(o) > 0):
            raise ValueError(f"PeriodicLoad: order={float(o)!r} must be finite and > 0")
        if not isinstance(a, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(a))):
            raise ValueError(f"PeriodicLoad: amplitude={np.asarray(a).tolist()} must be finite")
        self.base, self.amplitude, self.order = base, a, o
        self.phase = jnp.asarray(phase, dtype=float)
        self.node = node

    @property
    def rotating(self) -> bool:  # type: ignore[override]
        return self.base.rotating

    @property
    def steady(self) -> bool:  # type: ignore[override]
        return self.base.steady

    def a_eff(self, t):
        return self.base.a_eff(t)

    def omega(self, t):
        return self.base.omega(t)

    def omega_dot(self, t):
        return self.base.omega_dot(t)

    def external_load(self, t: Float[ArrayLike, ""], speed: Float[ArrayLike, ""]) -> Float[Array, " 6"]:
        """The load on the node's 6 DOFs at time `t` (s) for driving-shaft speed `speed` (rad/s)."""
        return self.amplitude * jnp.cos(self.order * jnp.abs(speed) * t + self.phase)
