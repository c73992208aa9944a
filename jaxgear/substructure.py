"""Condensed (reduced) substructures as equinox Modules.

A :class:`ReducedSubstructure` is the output of the build-time finite-element code in
``jaxgear.fe``: condensed mass, stiffness and gyroscopic matrices at a small set of
condensation nodes (6 DOF each, order ``ux, uy, uz, θx, θy, θz``, node-major: DOF ``6*i + j``
is DOF ``j`` of node ``i``), optionally followed by Craig–Bampton modal coordinates.

Fields that users differentiate stay JAX arrays: the mass matrix is stored as a linear
combination ``M = density_scale * M_base + Σ_d (m_d Mt_d + Id_d Md_d + Ip_d Mp_d)`` of
constant matrices, so that the gradient with respect to the material density scale and to
each disk's mass and inertias flows (docs/shafts.md#differentiable-masses: "fields that users
differentiate").
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")

NODE_KINDS = (
    "gear_mesh",
    "power_input",
    "power_output",
    "bearing",
    "geometric_feature",
    "measurement",
)


def rigid_body_vectors(positions: Float[ArrayLike, "nodes 3"]) -> Float[Array, "n6 6"]:
    """Rigid-body motion vectors of 6-DOF nodes about the origin (docs/shafts.md#guyan-condensation, docs/maneuvers.md#the-base-loads).

    Column `k < 3` is a unit translation along axis `k`; column `3 + k` is a unit rotation
    `ω = e_k` about the origin, which moves a node at `p` by $\\omega \\times p = -[p]_\\times
    \\omega$ and sets its rotational DOFs to $\\omega$. The one definition used by the
    build-time condensation (`jaxgear.fe.condense`) and the run-time base loads.

    **Arguments:**

    - `positions`: node positions, m, shape `(n_nodes, 3)` (NumPy or JAX).

    **Returns:** `R`, shape `(6 n_nodes, 6)` (translation columns dimensionless, rotation
    columns m/rad in the translational rows).
    """
    p = jnp.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"positions must have shape (n_nodes, 3), got {p.shape}")
    n = p.shape[0]
    z = jnp.zeros(n)
    # -[p]x per node, (n, 3, 3)
    px = jnp.stack([jnp.stack([z, p[:, 2], -p[:, 1]], -1),
                    jnp.stack([-p[:, 2], z, p[:, 0]], -1),
                    jnp.stack([p[:, 1], -p[:, 0], z], -1)], axis=1)
    eye = jnp.broadcast_to(jnp.eye(3), (n, 3, 3))
    top = jnp.concatenate([eye, px], axis=2)
    bot = jnp.concatenate([jnp.zeros((n, 3, 3)), eye], axis=2)
    return jnp.concatenate([top, bot], axis=1).reshape(6 * n, 6)


class ReducedSubstructure(eqx.Module):
    """A substructure condensed to its condensation nodes (docs/shafts.md#guyan-condensation).

    **Arguments:**

    - `name`: label of the substructure.
    - `node_names`, `node_kinds`: one entry per condensation node; kinds from `NODE_KINDS`.
    - `node_positions`: undeformed positions of the condensation nodes in the body frame, m,
      shape `(n_nodes, 3)`.
    - `K`: condensed stiffness, N/m (N/rad for rotations), shape `(n, n)`,
      `n = 6 n_nodes + n_modes`.
    - `M_base`: condensed mass from the distributed (material) mass at unit density scale, kg.
    - `Mt, Md, Mp`: per-disk condensed unit-mass / unit-diametral / unit-polar-inertia matrices,
      shape `(n_disks, n, n)`.
    - `G_base, Gp`: gyroscopic matrices per unit spin speed (rad/s) for the material and per
      unit disk polar inertia, shapes `(n, n)` and `(n_disks, n, n)`; skew-symmetric.
    - `L_base, Lt`: condensed body-load influence `Tᵀ M_full R_full` (shape `(n, 6)`, columns:
      unit translational accelerations x, y, z and unit angular accelerations about x, y, z
      through the body origin), so that the condensed inertial load of a rigid base
      acceleration `a` (6-vector) is exactly `-L a`; `Lt` per disk (unit mass).
    - `density_scale`: multiplies the material mass (1 = nominal density).
    - `disk_mass, disk_Id, disk_Ip`: disk properties, kg and kg·m², shape `(n_disks,)`.
    - `n_modes`: number of Craig–Bampton modal coordinates appended after the node DOFs.
    - `grounded`: whether the FE model was fixed somewhere (casing feet); a grounded
      substructure has no rigid-body modes.
    - `E`, `E_ref`: Young's modulus of the substructure's material, Pa (optional), and the
      modulus `K` was condensed at (static). The element stiffness of a Timoshenko beam or an
      isotropic solid is linear in E at fixed Poisson ratio, and the Guyan / Craig–Bampton
      shapes do not depend on its scale, so the condensed stiffness is exactly
      `(E / E_ref) K` (:attr:`stiffness`): `E` is the one copy of the modulus.
    """

    name: str = eqx.field(static=True)
    node_names: tuple[str, ...] = eqx.field(static=True)
    node_kinds: tuple[str, ...] = eqx.field(static=True)
    node_positions: Float[Array, "nodes 3"]
    K: Float[Array, "n n"]
    M_base: Float[Array, "n n"]
    Mt: Float[Array, "disks n n"]
    Md: Float[Array, "disks n n"]
    Mp: Float[Array, "disks n n"]
    G_base: Float[Array, "n n"]
    Gp: Float[Array, "disks n n"]
    L_base: Float[Array, "n 6"]
    Lt: Float[Array, "disks n 6"]
    density_scale: Float[Array, ""]
    disk_mass: Float[Array, " disks"]
    disk_Id: Float[Array, " disks"]
    disk_Ip: Float[Array, " disks"]
    n_modes: int = eqx.field(static=True, default=0)
    grounded: bool = eqx.field(static=True, default=False)
    E: Float[Array, ""] | None = None
    E_ref: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if (self.E is None) != (self.E_ref is None):
            raise ValueError(f"ReducedSubstructure {self.name!r}: give both E and E_ref or neither")
        n = 6 * len(self.node_names) + self.n_modes
        if self.K.shape != (n, n):
            raise ValueError(
                f"ReducedSubstructure {self.name!r}: K has shape {self.K.shape}, expected "
                f"({n}, {n}) for {len(self.node_names)} nodes and {self.n_modes} modes"
            )
        for kind in self.node_kinds:
            if kind not in NODE_KINDS:
                raise ValueError(
                    f"ReducedSubstructure {self.name!r}: unknown node kind {kind!r}; "
                    f"expected one of {NODE_KINDS}"
                )

    @property
    def n_dof(self) -> int:
        return 6 * len(self.node_names) + self.n_modes

    def with_modulus(self, E: float) -> ReducedSubstructure:
        """This substructure with Young's modulus `E` (Pa, the one `K` was condensed at) as
        its one stiffness parameter (`E = E_ref = E`; :attr:`stiffness` follows a `tree_at`
        on `E`)."""
        return dataclasses.replace(self, E=jnp.asarray(E, dtype=float), E_ref=float(E))

    @property
    def stiffness(self) -> Float[Array, "n n"]:
        """Condensed stiffness at the material's modulus, `(E / E_ref) K` (N/m, N/rad)."""
        return self.K if self.E is None else (self.E / self.E_ref) * self.K

    @property
    def M(self) -> Float[Array, "n n"]:
        """Condensed mass matrix, kg."""
        return (
            self.density_scale * self.M_base
            + jnp.einsum("d,dij->ij", self.disk_mass, self.Mt)
            + jnp.einsum("d,dij->ij", self.disk_Id, self.Md)
            + jnp.einsum("d,dij->ij", self.disk_Ip, self.Mp)
        )

    @property
    def G(self) -> Float[Array, "n n"]:
        """Gyroscopic matrix per unit spin speed (multiply by Ω in rad/s)."""
        return self.density_scale * self.G_base + jnp.einsum("d,dij->ij", self.disk_Ip, self.Gp)

    @property
    def L(self) -> Float[Array, "n 6"]:
        """Condensed body-load influence: inertial load of base acceleration `a` is `-L a`."""
        return self.density_scale * self.L_base + jnp.einsum("d,dij->ij", self.disk_mass, self.Lt)

    @property
    def R(self) -> Float[Array, "n 6"]:
        """Rigid-body vectors of this substructure's DOFs about the body origin (modal rows 0)."""
        R = rigid_body_vectors(self.node_positions)
        return jnp.concatenate([R, jnp.zeros((self.n_modes, 6))], axis=0)

    @property
    def body_load(self) -> Float[Array, "n 6"]:
        """Body-load influence used by the gearbox: `M R` for a free substructure (exact for
        Guyan and Craig–Bampton, with the disks' rotary inertia), `L` for a grounded one."""
        return self.L if self.grounded else self.M @ self.R

    def node_index(self, name: str) -> int:
        """Index of the condensation node called `name` (raises ValueError if absent)."""
        try:
            return self.node_names.index(name)
        except ValueError:
            raise ValueError(
                f"substructure {self.name!r} has no condensation node {name!r}; "
                f"nodes are {self.node_names}"
            ) from None

    def dofs(self, name: str) -> np.ndarray:
        """The 6 DOF indices of node `name` in this substructure's matrices."""
        i = self.node_index(name)
        return np.arange(6 * i, 6 * i + 6)
