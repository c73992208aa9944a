r"""The gear mesh element as the gearbox uses it (docs/gear-mesh.md).

:class:`GearMeshElement` wraps the reference element :class:`jaxgear.gear.mesh.GearMesh` with
what the coupled model needs on top of it: the mean (static) force for the static equilibrium,
the linearisation for the Ritz basis, the run-time form of the force for the solver
(:class:`jaxgear.gear.runtime.RuntimeMesh`, the same formula), the validity range of the
run-time fits (`da_max`) and the per-sample outputs including the Hertzian contact stress
(docs/gear-mesh.md#contact-stress).

The contact-line length behind the contact stress is a small model of its own
(:class:`AbstractContactLength`): the stiffness model's slice contacts fitted in phase and
centre distance (:class:`FittedContactLength`, built with the sliced stiffness so that the
stress and the stiffness see the same pairs), or the closed-form ISO 21771 line length
(:class:`GeometricContactLength`).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .contact import contact_line_length, hertz_line_contact_stress, reduced_radius_at_pitch_point
from .geometry import GearPairGeometry
from .mesh import GearMesh
from .runtime import RuntimeMesh

__all__ = [
    "AbstractContactLength",
    "FittedContactLength",
    "GearMeshElement",
    "GeometricContactLength",
    "SliceContactLength",
]


class AbstractContactLength(eqx.Module):
    """Total contact-line length of the mesh, m, as a function of mesh phase and offset."""

    @abc.abstractmethod
    def __call__(self, phase: Float[ArrayLike, ""], da: Float[ArrayLike, ""]) -> Float[Array, ""]:
        """Contact-line length, m, at mesh phase `phase` (cycles) and offset `da` (m)."""


class SliceContactLength(AbstractContactLength):
    """Σ gate·Δb/cos β_b of a sliced stiffness model's contacts (`stiffness.pairs`), m."""

    stiffness: eqx.Module

    def __call__(self, phase, da=0.0):
        c = self.stiffness.pairs(phase, da)
        return jnp.sum(c.gate) * c.slice_width / jnp.cos(self.stiffness.geom.beta_b)


class FittedContactLength(AbstractContactLength):
    """A fitted Fourier × Chebyshev form of a contact length (`fit_fourier_stiffness` output)."""

    fit: eqx.Module

    def __call__(self, phase, da=0.0):
        return self.fit(phase, da)


class GeometricContactLength(AbstractContactLength):
    """The ISO 21771 contact-line length (`jaxgear.gear.contact.contact_line_length`), m."""

    geometry: GearPairGeometry
    n_pairs: int = eqx.field(static=True)

    def __call__(self, phase, da=0.0):
        return contact_line_length(self.geometry, phase, self.geometry.a_w + da,
                                   n_pairs=self.n_pairs)


class GearMeshElement(eqx.Module):
    """The gear mesh element of the gearbox (module docstring).

    **Fields:**

    - `mesh`: the reference element, :class:`jaxgear.gear.mesh.GearMesh`.
    - `nu1`, `nu2`: Poisson ratios of pinion and wheel (contact stress; the Young's modulus is
      the mesh's own `mesh.E`, its one copy).
    - `contact`: the contact-line length model (:class:`AbstractContactLength`).
    - `da_max`: half-range of the centre-distance offset over which the run-time fits (mesh
      stiffness, geometry series) hold, m; a state beyond it is reported by the solve
      (`jaxgear.RESULTS.center_distance_out_of_range`).
    """

    mesh: GearMesh
    nu1: Float[Array, ""]
    nu2: Float[Array, ""]
    contact: AbstractContactLength
    da_max: Float[Array, ""]

    def static_force(self, q12: Float[Array, " 12"]) -> Float[Array, " 12"]:
        """Generalised force of the mean mesh (see `GearMesh.mean_force`), N and N·m."""
        return self.mesh.mean_force(q12, da_max=self.da_max)

    def preload_vector(self) -> Float[Array, " 12"]:
        """`k̄ b0 V`: the backlash preload of the linear starting guess of the static solve."""
        m = self.mesh
        V = m.projection(0.0)
        return m.mean_stiffness(jnp.zeros(())) * m.backlash.b0 * V

    def linearised_stiffness(self, da: Float[ArrayLike, ""]) -> Float[Array, "12 12"]:
        """`k̄ V Vᵀ` at offset `da`, N/m."""
        return self.mesh.linearised_stiffness(da)

    def generalized_force(self, t, q12, qd12, ramp=1.0) -> Float[Array, " 12"]:
        """Reference generalised force `−F_n V` (`GearMesh.force`), N and N·m."""
        return self.mesh.force(t, q12, qd12, ramp, da_max=self.da_max).generalized_force

    def runtime(self) -> RuntimeMesh:
        """The same force in run-time form (fits over |Δa| ≤ `da_max`; built per solve)."""
        return RuntimeMesh.from_mesh(self.mesh, self.da_max)

    def contact_length(self, phase, da) -> Float[Array, ""]:
        """Total contact-line length, m, at mesh phase `phase` and offset `da`."""
        return self.contact(phase, da)

    def outputs(self, t, q12, qd12) -> dict:
        """Mesh quantities at one instant, for the `Response` (SI)."""
        m = self.mesh
        f = m.force(t, q12, qd12, da_max=self.da_max)
        g = m.geometry
        phase = m.mesh_phase(t)
        da = jnp.clip(f.da, -self.da_max, self.da_max)
        a_w = g.a_w + da
        L = self.contact_length(phase, da)
        rho = reduced_radius_at_pitch_point(g, a_w)
        Fn = jnp.abs(f.F_n)
        loaded = (Fn > 0.0) & (L > 0.0)
        sigma = hertz_line_contact_stress(jnp.where(loaded, Fn, 1.0), jnp.where(loaded, L, 1.0),
                                          rho, m.E, self.nu1, m.E, self.nu2)
        return {
            "stiffness": f.k_m,
            "dte": f.delta,
            "ste": f.e,
            "backlash": f.b,
            "deflection": f.delta_m,
            "force_normal": f.F_n,
            "force_tangential": f.F_T,
            "force_radial": f.F_r,
            "force_axial": f.F_a,
            "center_distance_offset": f.da,
            "contact_length": L,
            "contact_stress": jnp.where(loaded, sigma, 0.0),
        }
