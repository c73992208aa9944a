r"""The assembled gearbox model and its equations of motion (docs/equations.md#the-equations).

Global DOFs are the condensed DOFs of the substructures stacked in the order
driving shaft, driven shaft, casing (no casing DOFs when the bearings sit on rigid ground) (6 per condensation node, `ux uy uz θx θy θz`, plus any
Craig–Bampton coordinates). In these coordinates

$$M\ddot q + (C_{lin} + Ω_1 G_1 + Ω_2 G_2)\dot q + K_{lin} q
  = F_{torque} + F_{mesh}(t, q, \dot q) + F_{nl}(t, q, \dot q) + F_{base}(t, q, \dot q),$$

- `K_lin`, `C_lin`: block-diagonal substructure stiffness plus the bearings of docs/bearings.md
  (their linearisation, scattered between journal and bore nodes, or onto the journal alone
  for a bearing to rigid ground) plus the load coupling (below);
- `F_mesh = −F_n V`: the nonlinear, smoothed mesh force of the gear mesh element at the two
  gear mesh nodes, with the instantaneous centre distance (docs/gear-mesh.md);
- `F_nl`: what the nonlinear bearings add to their linearisation (zero for linear bearings,
  which are never evaluated inside a solve); the mesh force and `F_nl` are applied by one
  loop over the nonlinear elements (:func:`nonlinear_force`) that the right-hand side, the
  static equilibrium and the post-processing share;
- `F_base`: the non-inertial loads of the maneuver (docs/maneuvers.md): one affine operator in the
  node translations and velocities (:class:`BaseLoads`), used in full coordinates by the static
  equilibrium and projected once onto the Ritz basis for the time integration.

**Drivetrain rotation and torque.** The input torque $T_{in} = P/Ω_{in}$ acts about +z at the
driving shaft's power input node. The driven machine is modelled as a torsional coupling of
stiffness $k_L$ (and damping from a damping ratio) between the power output node's θz and the
body. The θz DOFs are rotations *relative to the nominal rigid rotation* ($Ω_1 t$, $Ω_2 t$).
In static equilibrium the coupling twists until it carries $T_{out} = T_{in}\, r_{b2}/r_{b1}$,
so the mean mesh force carries the transmitted torque, $F_n = T_{in}/(r_{b1}\cos β_b)$, and the
drivetrain has no free rigid-body rotation (no drift). The coupling sets a low torsional mode
(the driven machine on its shaft), which is physical and lies well below f_m.

**Time integration formulation (see `jaxgear.solve`).** The response is written as
$q = q_s + Φ η$: $q_s$ is the exact static equilibrium of the full model under the mean loads
(mean mesh stiffness, nonlinear dead zone, instantaneous centre distance), and $Φ$ is a fixed
Ritz basis of the linear system's undamped modes (with the mean mesh stiffness) up to a cut-off
frequency, computed once at build time. The basis does not depend on the parameters a user
differentiates (it is held constant, `stop_gradient`): the reduced matrices
$Φ^T M Φ$, $Φ^T K Φ$ are recomputed from the parameters, so gradients are exact for the
reduced model. The mesh and base loads are evaluated in full coordinates at each right-hand
side (cheap: the mesh touches 12 DOFs).
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .bearing import AbstractBearing
from .gear.element import GearMeshElement
from .gear.runtime import RuntimeMesh
from .maneuver import AbstractManeuver
from .substructure import ReducedSubstructure

__all__ = [
    "AbstractNonlinearElement",
    "BaseLoads",
    "BearingCoupling",
    "Gearbox",
    "MeshCoupling",
    "base_loads",
    "element_forces",
    "model_bearings",
    "nonlinear_elements",
    "nonlinear_force",
    "skew",
]


def skew(w: Float[Array, " 3"]) -> Float[Array, "3 3"]:
    """Cross-product matrix `[w]×` (`[w]× v = w × v`)."""
    return jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


class Gearbox(eqx.Module):
    """The assembled, condensed gearbox (docs/equations.md).

    Built by :func:`jaxgear.build` from a :class:`jaxgear.Case`. All physical parameters users
    differentiate with respect to are JAX array leaves, each stored once: bearing stiffness and
    damping (`bearings[i].k`, `.c` for linear bearings), disk masses and inertias and the
    density scale of every substructure (`substructures[i].disk_mass`, ...), the transmitted
    power, the load coupling, the modal damping ratio and everything inside the gear mesh
    element. The input speed is stored once, as the mesh's pinion speed
    `mesh.mesh.omega1` (:attr:`speed`): the shafts' spin speeds, the input torque P/Ω and the
    mesh frequency inside the solve follow it, so `eqx.tree_at(lambda m: m.speed, ...)`
    changes the whole model consistently. (The static `f_mesh`, `f_shaft1`, `f_shaft2` label
    spectra and set the sampling window; they keep the built speed.)

    **Fields:**

    - `substructures`: (driving shaft, driven shaft[, casing]) `ReducedSubstructure`s; no
      casing substructure when every bearing sits on rigid ground.
    - `offsets`: first global DOF of each substructure.
    - `bearings`: the bearing elements (:class:`jaxgear.bearing.AbstractBearing`), in the
      case's order (docs/conventions.md#bearing-loads numbering for the built-in cases).
    - `mesh`: the gear mesh element (:class:`jaxgear.gear.element.GearMeshElement`).
    - `mesh_dofs`: the 12 global DOFs of the two gear mesh nodes (driving, then driven).
    - `input_dof`, `output_dof`: θz DOF of the power input / power output nodes.
    - `measurement_dofs`: the 6 DOFs of the casing measurement node, or None (rigid ground).
    - `power`: transmitted power, W (input torque `power / speed` about +z).
    - `load_stiffness`, `load_damping`: the load coupling.
    - `teeth`: tooth numbers (z1, z2) (the driven shaft spins at `−speed z1/z2`).
    - `modal_damping_ratio`: structural damping ratio of every retained mode.
    - `basis`, `basis_omega`: Ritz basis (n, m) and its nominal circular frequencies (m,).
    - `f_mesh`, `f_shaft1`, `f_shaft2`: mesh and shaft frequencies at the built speed, Hz.
    - `settings`: default `simulate` settings (a `jaxgear.case.Settings`).
    - `case`: the :class:`jaxgear.Case` the model was built from (static; outputs carry its
      text). A `tree_at` on the model does not change it.

    A gear train (:func:`jaxgear.build_train`, docs/gear-trains.md) fills the fields
    below as well; a two-shaft case leaves them at their defaults. `mesh`, `mesh_dofs`,
    `teeth`, `f_mesh`, `f_shaft1`, `f_shaft2` are then those of the train's first mesh, and
    `substructures` holds every shaft (in the train's order), then the casing.

    - `extra_meshes`, `extra_mesh_dofs`: the meshes after the first (None: none) and their
      12 DOFs each.
    - `mesh_names`: the name of every mesh, first one first (`()` for a two-shaft case).
    - `mesh_frequencies`: the mesh frequency of every mesh at the built speed, Hz.
    - `shaft_ratios`: spin of each shaft over the input speed (signed); None: the two shafts
      of a pair, `(1, −z1/z2)`.
    - `mesh_speed_ratios`: the spin of each mesh's gear a over the input speed (signed;
      `()`: a two-shaft model); the meshes after the first take their speed from it.
    - `load_dofs`, `load_ratios`, `load_powers`: the outputs with a given power: their θz
      DOFs, their shafts' speed ratios and their powers, W; each takes the torque
      `−P_k/(Ω ρ_k)` (the power output of the load coupling, `output_dof`, takes the rest).
    """

    substructures: tuple[ReducedSubstructure, ...]
    offsets: tuple[int, ...] = eqx.field(static=True)
    bearings: tuple[AbstractBearing, ...]
    mesh: GearMeshElement
    mesh_dofs: tuple[int, ...] = eqx.field(static=True)
    input_dof: int = eqx.field(static=True)
    output_dof: int = eqx.field(static=True)
    measurement_dofs: tuple[int, ...] | None = eqx.field(static=True)
    node_dofs: dict = eqx.field(static=True)
    power: Float[Array, ""]
    load_stiffness: Float[Array, ""]
    load_damping: Float[Array, ""]
    teeth: tuple[int, int] = eqx.field(static=True)
    modal_damping_ratio: Float[Array, ""]
    basis: Float[Array, "n m"]
    basis_omega: Float[Array, " m"]
    f_mesh: float = eqx.field(static=True)
    f_shaft1: float = eqx.field(static=True)
    f_shaft2: float = eqx.field(static=True)
    settings: Any = eqx.field(static=True)
    name: str = eqx.field(static=True)
    case: Any = eqx.field(static=True, default=None)
    # None rather than () for a two-shaft model: no empty-tuple node in the pytree
    extra_meshes: tuple[GearMeshElement, ...] | None = None
    extra_mesh_dofs: tuple[tuple[int, ...], ...] = eqx.field(static=True, default=())
    mesh_names: tuple[str, ...] = eqx.field(static=True, default=())
    mesh_frequencies: tuple[float, ...] = eqx.field(static=True, default=())
    shaft_ratios: tuple[float, ...] | None = eqx.field(static=True, default=None)
    load_dofs: tuple[int, ...] = eqx.field(static=True, default=())
    load_ratios: tuple[float, ...] = eqx.field(static=True, default=())
    load_powers: Float[Array, " k"] | None = None
    mesh_speed_ratios: tuple[float, ...] = eqx.field(static=True, default=())

    @property
    def meshes(self) -> tuple[GearMeshElement, ...]:
        """Every mesh element, the first (`mesh`) first. The other meshes' pinion speeds
        follow :attr:`speed` (`speed × mesh_speed_ratios[k]`, the spin of each mesh's gear a),
        so that `eqx.tree_at` on the speed reaches every mesh; their stored `omega1` leaves
        are not read."""
        if self.extra_meshes is None:
            return (self.mesh,)
        w = self.speed
        extra = tuple(
            eqx.tree_at(lambda e: e.mesh.omega1, el, w * r) if self.mesh_speed_ratios else el
            for el, r in zip(self.extra_meshes, self.mesh_speed_ratios[1:] or
                             (1.0,) * len(self.extra_meshes)))
        return (self.mesh, *extra)

    @property
    def meshes_dofs(self) -> tuple[tuple[int, ...], ...]:
        """The 12 global DOFs of each mesh of :attr:`meshes`."""
        return (self.mesh_dofs, *self.extra_mesh_dofs)

    @property
    def n_shafts(self) -> int:
        """Number of shaft substructures (2 for a gear pair)."""
        return 2 if self.shaft_ratios is None else len(self.shaft_ratios)

    @property
    def n_dof(self) -> int:
        return sum(s.n_dof for s in self.substructures)

    @property
    def n_modes(self) -> int:
        return self.basis.shape[1]

    @property
    def speed(self):  # no return annotation: `eqx.tree_at(lambda m: m.speed, ...)` passes a leaf
        """Input (driving shaft) speed about +z, rad/s, `()` (stored once, in the mesh element)."""
        return self.mesh.mesh.omega1

    @property
    def spin(self) -> Float[Array, " s"]:
        """Spin speeds of the shafts about +z, rad/s (driving, driven; or a train's shafts)."""
        w = self.speed
        if self.shaft_ratios is not None:
            return jnp.stack([w * r for r in self.shaft_ratios])
        z1, z2 = self.teeth
        return jnp.stack([w, -w * z1 / z2])

    @property
    def input_torque(self) -> Float[Array, ""]:
        """Input torque P/Ω about +z at the power input node, N·m."""
        return self.power / self.speed

    @property
    def shafts(self) -> tuple[ReducedSubstructure, ReducedSubstructure]:
        return self.substructures[0], self.substructures[1]

    # ---------------------------------------------------------------- assembled matrices
    def mass_matrix(self) -> Float[Array, "n n"]:
        """Block-diagonal condensed mass, kg."""
        return jax.scipy.linalg.block_diag(*[s.M for s in self.substructures])

    def stiffness_matrix(self) -> Float[Array, "n n"]:
        """Linear stiffness: substructures + bearings (linearised at 0) + load coupling, N/m."""
        K = jax.scipy.linalg.block_diag(*[s.stiffness for s in self.substructures])
        for b in self.bearings:
            K = _scatter_pair(K, b.fold_linearisation()[0], b.shaft_dofs, b.casing_dofs)
        K = K.at[self.output_dof, self.output_dof].add(self.load_stiffness)
        return K

    def damping_matrix(self) -> Float[Array, "n n"]:
        """Bearing + load coupling damping plus the gyroscopic matrices Ω_i G_i, N·s/m."""
        n = self.n_dof
        C = jnp.zeros((n, n))
        for b in self.bearings:
            C = _scatter_pair(C, b.fold_linearisation()[1], b.shaft_dofs, b.casing_dofs)
        C = C.at[self.output_dof, self.output_dof].add(self.load_damping)
        spin = self.spin
        for i in range(self.n_shafts):
            s, o = self.substructures[i], self.offsets[i]
            C = C.at[o : o + s.n_dof, o : o + s.n_dof].add(spin[i] * s.G)
        return C

    def body_load_matrix(self) -> Float[Array, "n 6"]:
        """Stacked condensed body-load influence `L` (inertial load of base accel a is −L a).

        For a free substructure (the shafts) this is `M* R*` (exact for Guyan and
        Craig–Bampton, and it includes the disks' rotary inertia under angular base
        acceleration); for a grounded one (the casing) the stored `Tᵀ M R_full`.
        """
        return jnp.concatenate([s.body_load for s in self.substructures], axis=0)

    def torque_vector(self) -> Float[Array, " n"]:
        T = jnp.zeros(self.n_dof).at[self.input_dof].set(self.input_torque)
        for k, (d, r) in enumerate(zip(self.load_dofs, self.load_ratios)):
            # an output of given power: the torque opposing its spin, T ω = −P
            T = T.at[d].add(-self.load_powers[k] / (self.speed * r))
        return T

    def translational_positions(self) -> tuple[np.ndarray, Float[Array, "k 3"]]:
        """Global indices of the node translational DOFs (k, 3) and node positions (k, 3)."""
        idx, pos = [], []
        for s, o in zip(self.substructures, self.offsets):
            for i in range(len(s.node_names)):
                idx.append(o + 6 * i + np.arange(3))
            pos.append(s.node_positions)
        return np.array(idx), jnp.concatenate(pos, axis=0)

    def base_loads(self) -> BaseLoads:
        """The base-load operator of this model in full coordinates (:class:`BaseLoads`)."""
        idx, pos = self.translational_positions()
        Grot = jnp.zeros((self.n_dof, 3))
        spin = self.spin
        gyro = []
        for i in range(self.n_shafts):
            s, o = self.substructures[i], self.offsets[i]
            # the rigid rotation of the whole shaft at Ω (node translations −p×Ω included, so
            # the condensed shape is a rigid rotation inside the elements too)
            R = s.R[:, 3:6]
            Grot = Grot.at[o : o + s.n_dof].add(-spin[i] * (s.G @ R))
            gyro.append((spin[i], s.G, R))
        return BaseLoads(L=self.body_load_matrix(), M=self.mass_matrix(), G=Grot, pos=pos,
                         gyro=tuple(gyro), offsets=tuple(self.offsets[:self.n_shafts]),
                         idx=tuple(int(i) for i in idx.reshape(-1)), projected=False)


def _scatter_pair(A, k6, ip, ic):
    ip = np.asarray(ip)
    A = A.at[np.ix_(ip, ip)].add(k6)
    if ic is None:  # bearing to rigid ground: the journal only
        return A
    ic = np.asarray(ic)
    A = A.at[np.ix_(ic, ic)].add(k6)
    A = A.at[np.ix_(ip, ic)].add(-k6)
    A = A.at[np.ix_(ic, ip)].add(-k6)
    return A


# ------------------------------------------------------------------------------ base loads


class BaseLoads(eqx.Module):
    r"""The non-inertial (d'Alembert) loads of the base motion as one affine operator (docs/maneuvers.md).

    $$F = -L\,[a_{eff};\ \dot Ω] - M P\,\mathrm{vec}\big(x_o (ΩΩ)^T + u A^T + 2\dot u W^T\big)
          + G\,Ω,\qquad W = [Ω]_×,\ A = W^2 + [\dot Ω]_×,$$

    - the translational and Euler loads of the rigid base (`L`, exact with consistent mass);
    - the centripetal load of the undeformed node positions `x_o` (`pos`) and the u-dependent
      centripetal/Euler stiffness and Coriolis terms, applied through the condensed mass `M`
      to the node translations `u` (`P`: the node translational DOFs, `idx`). These use the
      condensed mass at the condensation nodes, an approximation for the *position-dependent*
      part of the field (the uniform part, e.g. Ω²R on a centrifuge arm, is exact through `L`);
    - the gyroscopic moments of the spinning shafts on the rotating base
      ($G = -\sum_k Ω_k G_k R_{rot}$): the node angular velocity contains Ω, so the gyroscopic
      term $Ω_k G_k \dot q$ contributes $Ω_k G_k R_{rot} Ω$. With the G sign convention of
      `jaxgear.fe.beam` this gives the moment $dH/dt = Ω × (I_p Ω_k \hat z)$.

    One operator for both paths: :meth:`Gearbox.base_loads` gives it in full coordinates (the
    static equilibrium), :meth:`project` premultiplies it once by $(Φ^TMΦ)^{-1}Φ^T$ for the
    time integration, and :meth:`fold` folds a steady maneuver into the constant reduced
    operators. (Each form keeps the order of operations it had when the reference results
    were recorded, so that those results reproduce to round-off.) With Ω = 0 and Ω̇ = 0 every
    rotating-frame term is exactly zero (and skipped for maneuvers that never rotate).

    **Fields:** `L` (r, 6); `M` (r, n) in full coordinates, or its node-translation columns
    (r, 3k) once projected; `G` (r, 3); `gyro` (full form only: per shaft its spin, `G_k` and
    `R_rot`; None once projected); `pos` (k, 3) node positions, m; static: `offsets` of the shafts, `idx` the global
    indices of the node translations, row-major (3k,), `projected`.
    """

    L: Float[Array, "r 6"]
    M: Float[Array, "r c"]
    G: Float[Array, "r 3"]
    pos: Float[Array, "k 3"]
    # None once projected (not an empty tuple: a pytree without `()` nodes can be an ODE's
    # `args` under every diffrax adjoint; BacksolveAdjoint's tree_at fails on an empty tuple)
    gyro: tuple | None = None
    offsets: tuple[int, ...] = eqx.field(static=True, default=())
    idx: tuple[int, ...] = eqx.field(static=True, default=())
    projected: bool = eqx.field(static=True, default=False)

    def project(self, Minv: Float[Array, "m m"], Phi: Float[Array, "n m"]) -> BaseLoads:
        """The operator premultiplied by $(Φ^TMΦ)^{-1}Φ^T$ (`Minv` = $(Φ^TMΦ)^{-1}$)."""
        flat = np.asarray(self.idx)
        return BaseLoads(L=Minv @ (Phi.T @ self.L), M=Minv @ (Phi.T @ self.M)[:, flat],
                         G=Minv @ (Phi.T @ self.G), pos=self.pos, idx=self.idx, projected=True)

    def add_to(
        self,
        F: Float[Array, " r"],
        maneuver: AbstractManeuver,
        t: Float[ArrayLike, ""],
        u: Float[Array, " k3"],
        udot: Float[Array, " k3"],
    ) -> Float[Array, " r"]:
        """`F` plus the load at time `t` for node translations `u` and velocities `udot` (3k,)."""
        wd = maneuver.omega_dot(t)
        F = F - self.L @ jnp.concatenate([maneuver.a_eff(t), wd])
        if not maneuver.rotating:  # level flight: every rotating-frame term is zero (skipped)
            return F
        w = maneuver.omega(t)
        field = self._field(w, wd, u, udot)
        if self.projected:
            return F - self.M @ field + self.G @ w
        acc = jnp.zeros(self.M.shape[1]).at[np.asarray(self.idx)].set(field)
        F = F - self.M @ acc
        for o, (spin, Gk, R) in zip(self.offsets, self.gyro):
            F = F.at[o : o + Gk.shape[0]].add(-spin * (Gk @ (R @ w)))
        return F

    def __call__(self, maneuver: AbstractManeuver, t: Float[ArrayLike, ""],
                 u: Float[Array, " k3"], udot: Float[Array, " k3"]) -> Float[Array, " r"]:
        """The load at time `t` for node translations `u` and velocities `udot` (flat, (3k,))."""
        return self.add_to(jnp.zeros(self.L.shape[0]), maneuver, t, u, udot)

    def _field(self, w, wd, u, udot):
        W = skew(w)
        A = W @ W + skew(wd)
        k = self.pos.shape[0]
        return (self.pos @ (W @ W).T + u.reshape(k, 3) @ A.T
                + 2.0 * udot.reshape(k, 3) @ W.T).reshape(-1)

    def fold(
        self, c: Float[Array, " m"], A_lin: Float[Array, "m twom"], maneuver: AbstractManeuver,
        u_s: Float[Array, " k3"], P: Float[Array, "k3 m"],
    ) -> tuple[Float[Array, " m"], Float[Array, "m twom"]]:
        """Fold a steady maneuver (constant a_eff, Ω, Ω̇) into the reduced operators.

        With $u = u_s + P η$, $\\dot u = P\\dot η$ the (projected) load is affine in
        $(η, \\dot η)$; returns `(c, A_lin)` of $\\ddot η = -c - A_{lin}[η; \\dot η] + \\dots$ with
        the load included.
        """
        w, wd = maneuver.omega(0.0), maneuver.omega_dot(0.0)
        W = skew(w)
        A = W @ W + skew(wd)
        k = self.pos.shape[0]
        field0 = (self.pos @ (W @ W).T + u_s.reshape(k, 3) @ A.T).reshape(-1)
        L_u = jnp.kron(jnp.eye(k), A) @ P  # vec(u Aᵀ) = (I ⊗ A) vec(u), row-major
        L_ud = 2.0 * jnp.kron(jnp.eye(k), W) @ P
        c = c + self.L @ jnp.concatenate([maneuver.a_eff(0.0), wd]) + self.M @ field0 - self.G @ w
        A_lin = A_lin + jnp.concatenate([self.M @ L_u, self.M @ L_ud], axis=1)
        return c, A_lin


def base_loads(
    model: Gearbox,
    maneuver: AbstractManeuver,
    t: Float[ArrayLike, ""],
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
) -> Float[Array, " n"]:
    """Non-inertial loads of the base motion in full coordinates (:class:`BaseLoads`), shape `(n,)`."""
    op = model.base_loads()
    idx = np.asarray(op.idx)
    return op(maneuver, t, q[idx], qdot[idx])


# ----------------------------------------------------------------- nonlinear elements


class AbstractNonlinearElement(eqx.Module):
    """A nonlinear element of the assembled model on a set of global DOFs.

    `generalized_force` is what the element adds to the linear operators at time `t` (its
    linear part, if any, is already folded in); `static_force` the same under the mean
    (static) conditions. The one loop :func:`element_forces` evaluates every element for the
    right-hand side, the static equilibrium and the post-processing.
    """

    dofs: eqx.AbstractVar[tuple[int, ...]]

    @abc.abstractmethod
    def generalized_force(self, t, q, qdot, ramp) -> Float[Array, " d"]:
        """Generalised force on `dofs` at time `t` (ramp: start-up factor of the excitation)."""

    @abc.abstractmethod
    def static_force(self, q) -> Float[Array, " d"]:
        """Generalised force on `dofs` under the mean loads (static equilibrium)."""


class MeshCoupling(AbstractNonlinearElement):
    """The gear mesh on its 12 DOFs: `force_model` for the dynamics (the run-time form inside a
    solve), the element's mean force for the statics."""

    element: GearMeshElement
    force_model: RuntimeMesh | GearMeshElement
    dofs: tuple[int, ...] = eqx.field(static=True)

    def generalized_force(self, t, q, qdot, ramp):
        return self.force_model.generalized_force(t, q, qdot, ramp)

    def static_force(self, q):
        return self.element.static_force(q)


class BearingCoupling(AbstractNonlinearElement):
    """A nonlinear bearing: its force minus the linearisation `(K0, C0)` folded into K and C."""

    bearing: AbstractBearing
    K0: Float[Array, "6 6"]
    C0: Float[Array, "6 6"]
    dofs: tuple[int, ...] = eqx.field(static=True)

    def _split(self, q):
        return q[:6] - q[6:] if self.bearing.casing_dofs is not None else q

    def _on_dofs(self, R):
        return jnp.concatenate([-R, R]) if self.bearing.casing_dofs is not None else -R

    def generalized_force(self, t, q, qdot, ramp):
        x, xd = self._split(q), self._split(qdot)
        return self._on_dofs(self.bearing.force(x, xd, t) - self.K0 @ x - self.C0 @ xd)

    def static_force(self, q):
        x = self._split(q)
        return self._on_dofs(self.bearing.force(x, jnp.zeros_like(x), 0.0) - self.K0 @ x)


def nonlinear_elements(model: Gearbox, *, runtime: bool = False) -> tuple[AbstractNonlinearElement, ...]:
    """The model's nonlinear elements: the mesh (every mesh of a gear train, in order), then
    every bearing that is not `linear`.

    **Arguments:**

    - `model`: the gearbox.
    - `runtime`: use the run-time form of the mesh force (:class:`RuntimeMesh`, fitted here:
      call once per solve) instead of the reference `GearMesh.force`.
    """
    out: list[AbstractNonlinearElement] = []
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        force_model = el.runtime() if runtime else el
        out.append(MeshCoupling(element=el, force_model=force_model, dofs=dofs))
    # bearings: speeds from model.speed; at run time a class may evaluate all its bearings as
    # one element (AbstractBearing.run_time_group: the rolling bearings' vectorised set)
    bearings = model_bearings(model)
    groups: dict[type, list[AbstractBearing]] = {}
    for b in bearings:
        if not b.linear:
            groups.setdefault(type(b), []).append(b)
    fused = {cls: cls.run_time_group(bs) if runtime else None for cls, bs in groups.items()}
    for b in bearings:
        if not b.linear and fused[type(b)] is None:
            K0, C0 = b.fold_linearisation()
            out.append(BearingCoupling(bearing=b, K0=K0, C0=C0, dofs=b.dofs))
    out.extend(el for el in fused.values() if el is not None)
    return tuple(out)


def element_forces(
    elements: tuple[AbstractNonlinearElement, ...],
    t: Float[ArrayLike, ""],
    states,
    ramp: Float[ArrayLike, ""] = 1.0,
    *,
    static: bool = False,
) -> tuple[Float[Array, " d"], ...]:
    """The one loop over nonlinear elements: each element's generalised force on its DOFs.

    **Arguments:**

    - `elements`: from :func:`nonlinear_elements`.
    - `t`: time, s.
    - `states`: one `(q, qdot)` pair per element, on the element's DOFs.
    - `ramp`: start-up factor of the excitation (1: the physical element).
    - `static`: the mean (static) forces instead.
    """
    out = []
    for e, (q, qd) in zip(elements, states):
        out.append(e.static_force(q) if static else e.generalized_force(t, q, qd, ramp))
    return tuple(out)


def nonlinear_force(
    elements: tuple[AbstractNonlinearElement, ...],
    t: Float[ArrayLike, ""],
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    ramp: Float[ArrayLike, ""] = 1.0,
    *,
    static: bool = False,
) -> Float[Array, " n"]:
    """Sum of the nonlinear elements' generalised forces in full coordinates, shape `(n,)`."""
    idx = [np.asarray(e.dofs) for e in elements]
    gs = element_forces(elements, t, [(q[i], qdot[i]) for i in idx], ramp, static=static)
    F = jnp.zeros_like(q)
    for i, g in zip(idx, gs):
        F = F.at[i].add(g)
    return F


def _shaft_index(model: Gearbox, b: AbstractBearing) -> int:
    d = b.shaft_dofs[0]
    for i, (s, o) in enumerate(zip(model.substructures, model.offsets)):
        if o <= d < o + s.n_dof:
            return i
    raise ValueError(f"bearing {b.name!r}: journal DOF {d} is on no substructure")


def model_bearings(model: Gearbox) -> tuple[AbstractBearing, ...]:
    """`model.bearings`, every rolling bearing with its shaft and cage speed derived from the
    model's one stored speed (`model.spin` of its shaft), so that `eqx.tree_at` on
    `model.speed` reaches the cage (the varying-compliance frequency) and the lives in hours
    (`AbstractBearing.with_shaft_speed`: other bearings are returned as they are)."""
    spin = model.spin
    return tuple(b.with_shaft_speed(spin[_shaft_index(model, b)]) for b in model.bearings)
