"""Bearing elements joining a shaft journal node to a casing bore node or to rigid ground.

docs/bearings.md. A bearing sees the relative motion of its journal and bore,
``x = q_p − q_c`` and ``ẋ = q̇_p − q̇_c`` (6 DOFs each, ``ux uy uz θx θy θz``, body frame; with
rigid ground, ``q_c = 0``), and returns the load ``F_b(x, ẋ, t)`` the shaft puts on the bearing
(positive along +x when the journal is pushed towards +x relative to the bore). It acts as
``−F_b`` on the journal and ``+F_b`` on the casing. This is what jaxgear reports as *bearing
load*.

**The contract** (:class:`AbstractBearing`): a bearing is an equinox Module with the fields
`name`, `shaft_dofs`, `casing_dofs` (static; `casing_dofs = None` for a bearing to rigid
ground) and two methods,

- `force(q, qdot, t)`: ``F_b`` for the relative displacement/velocity (shape `(6,)`), N and N·m;
- `linearise(q0)`: the tangent stiffness and damping ``(K, C)`` (6×6) at the relative
  displacement `q0`.

A bearing whose force depends on its shaft's speed overrides `with_shaft_speed(omega)`
(by default the bearing itself): the build and the gearbox call it for every bearing with
the spin speed derived from the model's one stored speed. A class that evaluates all its
bearings faster as one vectorised element overrides `run_time_group` (the rolling bearings
do); by default each bearing is its own element.

The class attribute `linear` (default False) says that `force` *is* its linearisation
(``F_b = K x + C ẋ`` for every x): the gearbox then folds the bearing into its constant
operators once and never evaluates `force` during a solve. Every other bearing is folded in
with its linearisation at ``x = 0`` (or the constant linearisation its
`fold_linearisation` gives; it sets the Ritz basis and the start of the Newton
iteration), and the remainder ``F_b − K x − C ẋ`` is applied by the one loop over nonlinear
elements that the right-hand side, the static equilibrium and the post-processing share
(:func:`jaxgear.gearbox.nonlinear_force`).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

if TYPE_CHECKING:
    from .gearbox import AbstractNonlinearElement

__all__ = ["AbstractBearing", "LinearBearing", "bearing_load_components"]


class AbstractBearing(eqx.Module):
    """A bearing element between a shaft node and a casing node (or rigid ground).

    Subclasses give the fields `name` (str, static), `shaft_dofs` (the journal node's 6
    global DOFs, static) and `casing_dofs` (the bore node's 6 global DOFs, or None for rigid
    ground, static), and implement :meth:`force` and :meth:`linearise`. See the module
    docstring for the sign convention.
    """

    name: eqx.AbstractVar[str]
    shaft_dofs: eqx.AbstractVar[tuple[int, ...]]
    casing_dofs: eqx.AbstractVar[tuple[int, ...] | None]
    #: True when `force` equals `K x + C ẋ` of `linearise` everywhere (folded into the
    #: constant operators; `force` is then never called inside a solve)
    linear: ClassVar[bool] = False

    @abc.abstractmethod
    def force(
        self, q: Float[Array, " 6"], qdot: Float[Array, " 6"], t: Float[ArrayLike, ""]
    ) -> Float[Array, " 6"]:
        """Bearing load `F_b` (N, N·m) for the relative journal–bore motion.

        **Arguments:**

        - `q`: relative displacement journal − bore, m and rad, shape `(6,)`.
        - `qdot`: relative velocity, m/s and rad/s, shape `(6,)`.
        - `t`: time, s.

        **Returns:** `F_b`, shape `(6,)`.
        """

    @abc.abstractmethod
    def linearise(self, q0: Float[Array, " 6"]) -> tuple[Float[Array, "6 6"], Float[Array, "6 6"]]:
        """Tangent stiffness `∂F_b/∂q` (N/m, N·m/rad) and damping `∂F_b/∂q̇` at `q0`, `(6, 6)` each."""

    def fold_linearisation(self) -> tuple[Float[Array, "6 6"], Float[Array, "6 6"]]:
        """The constant `(K, C)` the gearbox folds into its linear operators (and the Ritz
        basis): by default :meth:`linearise` at `x = 0`. A bearing whose stiffness at zero
        load is (near) zero, e.g. one with clearance, folds a loaded linearisation instead
        (`jaxgear.rolling`); the split `F_b = K x + C ẋ + (F_b − K x − C ẋ)` is exact for
        any constant `(K, C)`."""
        return self.linearise(jnp.zeros(6))

    def with_shaft_speed(self, omega: Float[ArrayLike, ""]) -> AbstractBearing:
        """This bearing on a shaft turning at `omega` (rad/s). The build and the gearbox call
        it for every bearing with its shaft's spin speed; a bearing whose force depends on
        the speed (a rolling bearing's cage, `jaxgear.rolling`) overrides it. By default the
        bearing is returned unchanged."""
        del omega
        return self

    @classmethod
    def run_time_group(cls, bearings: Sequence[AbstractBearing]) -> AbstractNonlinearElement | None:
        """One nonlinear element that evaluates `bearings` (all of this class, speeds set)
        together during a solve, or None (the default): each bearing then has its own
        coupling (:class:`jaxgear.gearbox.BearingCoupling`). A class whose force is cheaper
        vectorised over its bearings overrides it (the rolling bearings'
        :class:`jaxgear.rolling.RollingBearingSet`); the static equilibrium and the reference
        forms always use the per-bearing couplings."""
        del bearings
        return None

    @property
    def dofs(self) -> tuple[int, ...]:
        """The element's global DOFs: journal, then bore (journal only for rigid ground)."""
        return self.shaft_dofs + (() if self.casing_dofs is None else self.casing_dofs)

    def relative(self, q: Float[Array, "... n"], qdot: Float[Array, "... n"]):
        """Relative displacement and velocity journal − bore from global `q`, `qdot`."""
        ip = np.asarray(self.shaft_dofs)
        if self.casing_dofs is None:
            return q[..., ip], qdot[..., ip]
        ic = np.asarray(self.casing_dofs)
        return q[..., ip] - q[..., ic], qdot[..., ip] - qdot[..., ic]

    def load(self, q: Float[Array, " n"], qdot: Float[Array, " n"],
             t: Float[ArrayLike, ""] = 0.0) -> Float[Array, " 6"]:
        """Bearing load `F_b` (N, N·m) from the global displacements and velocities."""
        x, xd = self.relative(q, qdot)
        return self.force(x, xd, t)


def _check_diagonal(owner: str, name: str, field_name: str, v) -> None:
    # the shape is known under tracing too (checked inside jit/vmap as well); the values
    # only when concrete
    if jnp.shape(v) != (6,):
        raise ValueError(f"{owner} {name!r}: {field_name} has shape {jnp.shape(v)}, expected (6,)")
    if isinstance(v, jax.core.Tracer):
        return
    arr = np.asarray(v)
    if np.any(arr < 0) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner} {name!r}: {field_name} = {arr.tolist()} must be finite and >= 0")


class LinearBearing(AbstractBearing):
    """Linear 6×6 bearing: diagonal radial/axial/tilting stiffness and damping, θz free.

    $F_b = \\mathrm{diag}(k)\\,x + \\mathrm{diag}(c)\\,\\dot x$. Zero entries are allowed: a
    floating bearing has `k[2] = 0` (no axial stiffness), a bearing without moment stiffness
    `k[3:5] = 0`.

    **Arguments:**

    - `name`: label.
    - `k`: stiffness diagonal `(kx, ky, kz, kθx, kθy, kθz)`, N/m and N·m/rad, shape `(6,)`.
    - `c`: damping diagonal, N·s/m and N·m·s/rad, shape `(6,)`.
    - `shaft_dofs`, `casing_dofs`: global DOF indices of the journal and bore nodes
      (`casing_dofs=None`: the bore is rigid ground).
    """

    name: str = eqx.field(static=True)
    # shape (6,), checked in __check_init__ (a ValueError naming the field, not a type error)
    k: Float[Array, ...]
    c: Float[Array, ...]
    shaft_dofs: tuple[int, ...] = eqx.field(static=True)
    casing_dofs: tuple[int, ...] | None = eqx.field(static=True)
    linear: ClassVar[bool] = True

    def __check_init__(self):
        _check_diagonal("LinearBearing", self.name, "k", self.k)
        _check_diagonal("LinearBearing", self.name, "c", self.c)

    @property
    def K(self) -> Float[Array, "6 6"]:
        return jnp.diag(self.k)

    @property
    def C(self) -> Float[Array, "6 6"]:
        return jnp.diag(self.c)

    def force(self, q, qdot, t=0.0):
        return self.k * q + self.c * qdot

    def linearise(self, q0):
        return self.K, self.C


def bearing_load_components(F: Float[Array, "... 6"]) -> dict[str, Float[Array, ...]]:
    """x, y, z components, radial resultant √(Fx²+Fy²) and its angle atan2(Fy, Fx) (rad)."""
    fx, fy, fz = F[..., 0], F[..., 1], F[..., 2]
    return {
        "x": fx,
        "y": fy,
        "z": fz,
        "radial": jnp.sqrt(fx**2 + fy**2 + 1e-30),
        "angle": jnp.arctan2(fy, fx),
    }
