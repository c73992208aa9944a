r"""Rolling-element bearings: per-element Hertz contact with clearance (docs/bearings.md).

A :class:`RollingBearing` is a nonlinear bearing of the element contract of
`jaxgear.bearing` (``force(q, qdot, t)``, ``linearise(q0)``). Its load is the sum over the
rolling elements at their angular positions (Harris & Kotzalas, *Rolling Bearing Analysis*;
the 5-DOF form of Lim & Singh 1990). Element ``j`` of ``Z`` sits at

$$ψ_j(t) = ψ_0 + 2πj/Z + ω_c t,\qquad ω_c = \tfrac{ω_s}{2}\Big(1 - \frac{D_w}{d_m}\cos α_0\Big)$$

(kinematic cage speed, inner ring turning at the shaft speed ``ω_s``, outer ring fixed).
With the relative journal displacement ``x = (u_x, u_y, u_z, θ_x, θ_y, θ_z)`` and ``R = d_m/2``:

- radial approach ``δ_r,j = u_x cos ψ_j + u_y sin ψ_j − c_r`` (``c_r``: radial clearance,
  half the diametral clearance; negative = preload), axial approach
  ``δ_z,j = u_z + R(θ_x sin ψ_j − θ_y cos ψ_j)``;
- **ball**: groove curvature centres ``A_0 = (f_i + f_o − 1) D_w`` apart, contact deflection
  ``δ_j = √((A_0 sin α_0 + δ_z,j)² + (A_0 cos α_0 + δ_r,j)²) − A_0`` and loaded contact angle
  ``tan α_j = (A_0 sin α_0 + δ_z,j)/(A_0 cos α_0 + δ_r,j)``; ``Q_j = K_n [δ_j]_+^{3/2}``;
- **cylindrical roller**: ``n_s`` slices along the roller (tilt), slice approach
  ``δ_jk = δ_r,j + z_k(θ_y cos ψ_j − θ_x sin ψ_j)``, ``q_jk = (K_n/n_s)[δ_jk]_+^{10/9}``. An NU
  bearing (no flanges) carries no axial load; a flanged one (NUP) adds a two-sided axial
  roller-end/flange contact per roller (an estimate: the line-contact law over a quarter of
  the roller diameter, with the same clearance);
- ``[·]_+`` is smoothed as the gear backlash is: ``ε softplus(δ/ε)`` (error ≤ ε ln 2);
- the load is ``F_b = Σ_j Q_j ∂δ_j/∂x`` (the gradient of the contact energy, so the tangent
  stiffness is symmetric), with ``∂δ_j/∂x = (cos α_j cos ψ_j, cos α_j sin ψ_j, sin α_j,
  R sin α_j sin ψ_j, −R sin α_j cos ψ_j, 0)``;
- **damping** (the choice documented in docs/bearings.md): each contact has a viscous
  damper proportional to its own tangent stiffness, ``Q_d,j = β k_j δ̇_j``, with
  ``k_j = ∂Q_j/∂δ_j`` and ``δ̇_j = ∂δ_j/∂x · ẋ``; so the bearing's damping matrix is
  ``β`` times its tangent stiffness. ``β = 1e-5 s`` by default, inside the range
  ``(0.25…2.5)·10⁻⁵ s`` that Krämer (*Dynamics of Rotors and Foundations*, 1993) gives for
  rolling bearings.

The 6×6 tangent stiffness is ``jax.jacfwd`` of the force (:meth:`RollingBearing.linearise`),
never a hand formula. The contact constants follow from Hertz theory
(:func:`hertz_point_constant`, :func:`line_contact_constant`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jaxtyping import Array, ArrayLike, Float

from .bearing import AbstractBearing
from .gearbox import AbstractNonlinearElement, Gearbox
from .maneuver import AbstractManeuver

__all__ = [
    "RollingBearing",
    "RollingBearingSet",
    "ball_contact_constant",
    "hertz_point_constant",
    "hertz_point_stress",
    "line_contact_constant",
    "loaded_model",
    "reference_linearisation",
]

_X_MIN = -400.0  # smoothed-ramp argument floor: keeps exp(x) ~ 1e-174 and every product after it
# normal (an open contact far from touching, x < -690, made denormal numbers, ~100x slower on a CPU);
# the load it leaves, ~K (1e-181 m)^n, is below 1e-180 N
_TINY = 1e-200  # floor of the smoothed approach, m: keeps δ^(n−1) finite where contact is lost
#: Palmgren's line-contact constant for steel, per roller–raceway contact (Harris &
#: Kotzalas): Q = 8.06e4 L^{8/9} δ^{10/9} in N, mm; in SI 8.06e10 L^{8/9} δ^{10/9}
_K_LINE_STEEL = 8.06e10
_E_EFF_STEEL = 206e9 / (1.0 - 0.3**2)  # E/(1−ν²) of the steel Palmgren's constant is for


def _curvatures(D, dm, f, alpha, inner: bool):
    """Principal curvatures (ρ1x, ρ1y, ρ2x, ρ2y) of ball and raceway, 1/m (x: rolling)."""
    g = D * jnp.cos(alpha) / dm
    r1 = 2.0 / D
    r2x = r1 * g / (1.0 - g) if inner else -r1 * g / (1.0 + g)
    r2y = -1.0 / (f * D)
    return r1, r1, r2x, r2y


def _hertz_point(rho, E_eff):
    r1x, r1y, r2x, r2y = rho
    Rx = 1.0 / (r1x + r2x)
    Ry = 1.0 / (r1y + r2y)
    ratio = Ry / Rx  # >= 1 for a ball in a groove
    # Hamrock & Brewe (1983) approximations of the ellipticity and the elliptic integrals
    k = 1.0339 * ratio**0.6360
    Ek = 1.0003 + 0.5968 / ratio
    Fk = 1.5277 + 0.6023 * jnp.log(ratio)
    R = Rx * Ry / (Rx + Ry)
    return k, Ek, Fk, R


def hertz_point_constant(
    rho: tuple[Float[ArrayLike, ""], ...], E_eff: Float[ArrayLike, ""]
) -> Float[Array, ""]:
    r"""Hertz point-contact constant `K` of ``Q = K δ^{3/2}``, N/m^1.5.

    $K = π k E' \sqrt{2 \mathcal{E} R / 9}\,/\,\mathcal{F}^{3/2}$ with the ellipticity `k`
    and the elliptic integrals `ℰ`, `ℱ` from the Hamrock–Brewe approximations (Hamrock &
    Dowson, *Ball Bearing Lubrication*, 1981; error about 1–3 %).

    **Arguments:**

    - `rho`: principal curvatures `(ρ1x, ρ1y, ρ2x, ρ2y)` of the two bodies, 1/m (x: the
      direction of the smaller equivalent radius; concave negative).
    - `E_eff`: `E' = 2/((1−ν₁²)/E₁ + (1−ν₂²)/E₂)`, Pa.

    **Returns:** `K`, N/m^1.5.
    """
    k, Ek, Fk, R = _hertz_point(rho, E_eff)
    return jnp.asarray(jnp.pi * k * E_eff * jnp.sqrt(2.0 * Ek * R / 9.0) / Fk**1.5)


def hertz_point_stress(
    Q: Float[ArrayLike, ...], rho: tuple[Float[ArrayLike, ""], ...], E_eff: Float[ArrayLike, ""]
) -> Float[Array, ...]:
    """Maximum Hertz contact pressure `3Q/(2πab)` of a point contact under load `Q` (N), Pa.

    Semi-axes `a = (6k²ℰQR/(πE'))^{1/3}`, `b = (6ℰQR/(πkE'))^{1/3}` (Hamrock & Dowson).
    """
    k, Ek, _Fk, R = _hertz_point(rho, E_eff)
    s = (6.0 * Ek * R / (jnp.pi * E_eff)) ** (1.0 / 3.0)
    # a b = s² Q^{2/3} (k² / k)^{1/3} = s² k^{1/3} Q^{2/3}
    return 3.0 * Q ** (1.0 / 3.0) / (2.0 * jnp.pi * s**2 * k ** (1.0 / 3.0))


def ball_contact_constant(D, dm, f_i, f_o, alpha, E_eff) -> Float[Array, ""]:
    """Load–deflection constant `K_n` of a ball between both raceways, N/m^1.5.

    Inner and outer contact in series: `K_n = (K_i^{−2/3} + K_o^{−2/3})^{−3/2}`.
    **Arguments:** ball diameter `D`, pitch diameter `dm` (m), osculations `f_i`, `f_o`,
    contact angle `alpha` (rad), `E_eff` (Pa).
    """
    Ki = hertz_point_constant(_curvatures(D, dm, f_i, alpha, True), E_eff)
    Ko = hertz_point_constant(_curvatures(D, dm, f_o, alpha, False), E_eff)
    return jnp.asarray((Ki ** (-2.0 / 3.0) + Ko ** (-2.0 / 3.0)) ** -1.5)


def line_contact_constant(L, E_eff) -> Float[Array, ""]:
    """Load–deflection constant `K_n` of a roller of effective length `L` (m) between both
    raceways, N/m^(10/9).

    Palmgren's per-contact law `Q = 8.06·10⁴ L^{8/9} δ^{10/9}` (N, mm; Harris & Kotzalas),
    scaled by `E'/E'_steel`; two equal contacts in series, `K_n = K_l / 2^{10/9}`.
    """
    Kl = _K_LINE_STEEL * (E_eff / _E_EFF_STEEL) * L ** (8.0 / 9.0)
    return jnp.asarray(Kl / 2.0 ** (10.0 / 9.0))


class RollingBearing(AbstractBearing):
    """A rolling-element bearing with per-element Hertz contact (module docstring).

    Built from a case by :class:`jaxgear.BallBearing` / :class:`jaxgear.RollerBearing`.
    Geometry and material are JAX leaves (differentiable: clearance, sizes, ...); the element
    count, the kind and the slices are static.

    **Fields:**

    - `kind`: ``"ball"`` or ``"roller"``; `n_elements` `Z`; `n_slices` (roller tilt slices);
      `flanged` (roller: axial flange contact, NUP; False: NU, no axial load).
    - `pitch_diameter` `d_m`, `element_diameter` `D_w`, `length` (roller effective length),
      m; `clearance` radial clearance `c_r`, m (negative: preload); `contact_angle` `α_0`,
      rad; `osculation_inner`, `osculation_outer` (ball).
    - `E_eff`: `E/(1−ν²)` of the rings and elements, Pa; `smoothing` ε, m;
      `damping_time` β, s; `cage_speed` ω_c, rad/s; `psi0`: angle of element 0 at t = 0, rad.
    - `C`, `C0`: basic dynamic and static load ratings, N; `f0`: ISO 281 factor (ball).
    - `shaft_speed`: the inner ring's speed, rad/s (the life in hours).
    - `K_fold`, `C_fold`: the constant 6×6 linearisation the gearbox folds into its linear
      operators (:meth:`fold_linearisation`): any constant split is exact, it sets the Ritz
      basis and the Newton start (:func:`reference_linearisation`).
    - `K_res`: a small residual stiffness diagonal (N/m, N·m/rad) in parallel with the
      contacts: it holds the journal inside the clearance (physically the lubricant film,
      seals and cage; by default 1e-4 of the reference linearisation's diagonal) and keeps
      the static problem regular where every contact is open. 0 gives the pure contact model.
    - `K_n`: the element's load–deflection constant, derived from the geometry and the
      material (:meth:`contact_constant`) when the bearing is made, and stored so that a
      solve does not recompute it at every step. After changing the geometry or `E_eff`
      (e.g. with `eqx.tree_at`), call :meth:`with_geometry` to derive it again (and
      differentiate through that call: a size parameter's gradient then includes `K_n`).
    """

    name: str = eqx.field(static=True)
    shaft_dofs: tuple[int, ...] = eqx.field(static=True)
    casing_dofs: tuple[int, ...] | None = eqx.field(static=True)
    kind: str = eqx.field(static=True)
    n_elements: int = eqx.field(static=True)
    n_slices: int = eqx.field(static=True)
    flanged: bool = eqx.field(static=True)
    pitch_diameter: Float[Array, ""]
    element_diameter: Float[Array, ""]
    length: Float[Array, ""]
    clearance: Float[Array, ""]
    contact_angle: Float[Array, ""]
    osculation_inner: Float[Array, ""]
    osculation_outer: Float[Array, ""]
    E_eff: Float[Array, ""]
    smoothing: Float[Array, ""]
    damping_time: Float[Array, ""]
    cage_speed: Float[Array, ""]
    psi0: Float[Array, ""]
    C: Float[Array, ""]
    C0: Float[Array, ""]
    f0: Float[Array, ""]
    shaft_speed: Float[Array, ""]
    K_fold: Float[Array, "6 6"]
    C_fold: Float[Array, "6 6"]
    K_n: Float[Array, ""]
    K_res: Float[Array, " 6"]

    # ------------------------------------------------------------------------ geometry
    @property
    def exponent(self) -> float:
        """Load–deflection exponent: 3/2 (ball, point contact), 10/9 (roller, line contact)."""
        return 1.5 if self.kind == "ball" else 10.0 / 9.0

    @property
    def life_exponent(self) -> float:
        """ISO 281 life exponent p: 3 (ball), 10/3 (roller)."""
        return 3.0 if self.kind == "ball" else 10.0 / 3.0

    @property
    def A0(self) -> Float[Array, ""]:
        """Distance of the groove curvature centres `(f_i + f_o − 1) D_w`, m (ball)."""
        return (self.osculation_inner + self.osculation_outer - 1.0) * self.element_diameter

    def contact_constant(self) -> Float[Array, ""]:
        """`K_n` of one element between both raceways (N/m^1.5 ball, N/m^(10/9) roller)."""
        if self.kind == "ball":
            return ball_contact_constant(self.element_diameter, self.pitch_diameter,
                                         self.osculation_inner, self.osculation_outer,
                                         self.contact_angle, self.E_eff)
        return line_contact_constant(self.length, self.E_eff)

    def with_geometry(self) -> RollingBearing:
        """This bearing with `K_n` derived again from its geometry and material."""
        return eqx.tree_at(lambda b: b.K_n, self, self.contact_constant())

    def angles(self, t: Float[ArrayLike, ""]) -> Float[Array, " Z"]:
        """Angular positions `ψ_j(t)` of the elements, rad, shape `(Z,)`."""
        j = jnp.arange(self.n_elements, dtype=float)
        return self.psi0 + 2.0 * jnp.pi * j / self.n_elements + self.cage_speed * t

    def cage_frequency_ratio(self) -> Float[Array, ""]:
        """`ω_c / ω_s = (1 − D_w cos α_0 / d_m) / 2` (outer ring fixed)."""
        return 0.5 * (1.0 - self.element_diameter * jnp.cos(self.contact_angle)
                      / self.pitch_diameter)

    def with_shaft_speed(self, omega: Float[ArrayLike, ""]) -> RollingBearing:
        """This bearing on a shaft turning at `omega` (rad/s): sets the kinematic cage speed."""
        omega = jnp.asarray(omega, dtype=float)
        b = eqx.tree_at(lambda b: b.shaft_speed, self, omega)
        return eqx.tree_at(lambda b: b.cage_speed, b, omega * self.cage_frequency_ratio())

    # ------------------------------------------------------------------------ contacts
    def contacts(self, q: Float[Array, " 6"], t: Float[ArrayLike, ""]):
        """Approach `δ` (m), gradient `∂δ/∂x` (per unit of `q`), constant `K` of every contact.

        **Returns:** `(δ, G, K)`, shapes `(N,)`, `(N, 6)`, `(N,)`; `N = Z` (ball),
        `Z n_s` (+ `2Z` flange contacts, flanged roller), elements first.
        """
        psi = self.angles(t)
        c, s = jnp.cos(psi), jnp.sin(psi)
        R = 0.5 * self.pitch_diameter
        ux, uy, uz, tx, ty = q[0], q[1], q[2], q[3], q[4]
        dr = ux * c + uy * s - self.clearance
        dz = uz + R * (tx * s - ty * c)
        zero = jnp.zeros_like(c)
        Kn = self.K_n
        if self.kind == "ball":
            A0 = self.A0
            sz = A0 * jnp.sin(self.contact_angle) + dz
            rr = A0 * jnp.cos(self.contact_angle) + dr
            rho = jnp.sqrt(sz**2 + rr**2)
            ca, sa = rr / rho, sz / rho
            G = jnp.stack([ca * c, ca * s, sa, R * sa * s, -R * sa * c, zero], axis=-1)
            return rho - A0, G, jnp.full(c.shape, Kn)
        ns = self.n_slices
        L = self.length
        zk = (jnp.arange(ns, dtype=float) + 0.5) / ns * L - 0.5 * L  # (ns,)
        d = dr[:, None] + zk[None, :] * (ty * c - tx * s)[:, None]  # (Z, ns)
        one = jnp.ones((self.n_elements, ns))
        G = jnp.stack([c[:, None] * one, s[:, None] * one, 0.0 * one,
                       -zk[None, :] * s[:, None], zk[None, :] * c[:, None], 0.0 * one], axis=-1)
        delta, G, K = d.reshape(-1), G.reshape(-1, 6), jnp.full(d.size, Kn / ns)
        if self.flanged:
            Kf = line_contact_constant(0.25 * self.element_diameter, self.E_eff)
            Gz = jnp.stack([zero, zero, jnp.ones_like(c), R * s, -R * c, zero], axis=-1)
            delta = jnp.concatenate([delta, dz - self.clearance, -dz - self.clearance])
            G = jnp.concatenate([G, Gz, -Gz])
            K = jnp.concatenate([K, jnp.full(2 * c.shape[0], Kf)])
        return delta, G, K


    @classmethod
    def run_time_group(cls, bearings: Sequence[AbstractBearing]) -> RollingBearingSet:
        """All the model's rolling bearings of this class in one vectorised element during a
        solve (:class:`RollingBearingSet`): one evaluation of every contact per step."""
        return RollingBearingSet.of(list(bearings))
    def _contact_loads(self, delta, K):
        return _smoothed_loads(delta, K, self.smoothing, self.exponent)

    def force(self, q, qdot, t=0.0):
        """Bearing load `F_b = Σ (Q_j + β k_j δ̇_j) ∂δ_j/∂x + K_res x` (N, N·m), shape `(6,)`.

        Evaluated by the vectorised contact kernel (:class:`RollingBearingSet`, one bearing);
        :meth:`contacts` is the same geometry written per contact (tests compare the two).
        Its derivative with respect to `q` and `qdot` is the 6×6 tangent (six directions
        through the kernel) times the tangent of `q`, `qdot` (:func:`_force`): a Jacobian
        over a whole model's DOFs (the static equilibrium's Newton steps) then costs six
        kernel directions instead of one per DOF."""
        return _force(self, jnp.asarray(q), jnp.asarray(qdot), jnp.asarray(t, dtype=float))

    def linearise(self, q0):
        """Tangent stiffness and damping at `q0` (t = 0), by `jax.jacfwd` of :meth:`force`."""
        z = jnp.zeros(6)
        K = jax.jacfwd(lambda x: self.force(x, z, 0.0))(q0)
        C = jax.jacfwd(lambda v: self.force(q0, v, 0.0))(z)
        return K, C

    def fold_linearisation(self):
        """The constant `(K, C)` folded into the gearbox's linear operators (`K_fold`, `C_fold`)."""
        return self.K_fold, self.C_fold

    # ---------------------------------------------------------------------- post-processing
    def element_loads(self, q: Float[Array, " 6"], t: Float[ArrayLike, ""] = 0.0
                      ) -> Float[Array, " Z"]:
        """Contact load `Q_j` of each rolling element, N, shape `(Z,)` (roller: over its slices;
        flange contacts not included)."""
        delta, _, K = self.contacts(q, t)
        Q, _ = self._contact_loads(delta, K)
        if self.kind == "ball":
            return Q
        return Q[: self.n_elements * self.n_slices].reshape(self.n_elements, self.n_slices).sum(1)

    def contact_stress(self, q: Float[Array, " 6"], t: Float[ArrayLike, ""] = 0.0
                       ) -> Float[Array, " N"]:
        """Maximum Hertz pressure of each element's inner-ring contact (the more conformal-less,
        higher-stressed one), Pa, shape `(Z,)` (roller: each slice, `(Z n_s,)`)."""
        delta, _, K = self.contacts(q, t)
        Q, _ = self._contact_loads(delta, K)
        if self.kind == "ball":
            rho = _curvatures(self.element_diameter, self.pitch_diameter, self.osculation_inner,
                              self.contact_angle, True)
            return hertz_point_stress(Q, rho, self.E_eff)
        # line contact: p0 = √(q E'/(2π R)), q = slice load per length, R of roller–inner ring
        qs = Q[: self.n_elements * self.n_slices] / (self.length / self.n_slices)
        g = self.element_diameter / self.pitch_diameter
        R = 0.5 * self.element_diameter * (1.0 - g)
        return jnp.sqrt(qs * self.E_eff / (2.0 * jnp.pi * R))


def _force_plain(b, q, qdot, t):
    tab = _ContactTable.of((b,))
    return tab.loads(q[None, :], qdot[None, :], t)[0] + b.K_res * q


_force = jax.custom_jvp(_force_plain)


def _force_jvp(primals, tangents):
    """`dF = K dq + C dq̇ + (∂F/∂(b, t))(db, dt)`, with `K`, `C` by `jax.jacfwd` over the six
    components (computed from the primals once, whatever the number of tangent directions);
    the bearing's own parameters (clearance, sizes, ...) and the time by `jax.jvp`. Tangents
    that are known to be zero are skipped (`symbolic_zeros`)."""
    b, q, qd, t = primals
    db, dq, dqd, dt = tangents
    zero = lambda v: isinstance(v, SymbolicZero)
    F = _force_plain(b, q, qd, t)
    dF = jnp.zeros_like(F)
    if not zero(dq):
        dF = dF + jax.jacfwd(lambda x: _force_plain(b, x, qd, t))(q) @ dq
    if not zero(dqd):
        dF = dF + jax.jacfwd(lambda v: _force_plain(b, q, v, t))(qd) @ dqd
    db_leaves = jax.tree_util.tree_leaves(db, is_leaf=zero)
    if not (zero(dt) and all(zero(v) for v in db_leaves)):
        b_leaves, tree = jax.tree_util.tree_flatten(b)
        db = jax.tree_util.tree_unflatten(
            tree, [jnp.zeros_like(p) if zero(v) else v for p, v in zip(b_leaves, db_leaves)])
        dt = jnp.zeros_like(t) if zero(dt) else dt
        dF = dF + jax.jvp(lambda b, t: _force_plain(b, q, qd, t), (b, t), (db, dt))[1]
    return F, dF


_force.defjvp(_force_jvp, symbolic_zeros=True)


# fdlibm's split of ln 2 (the high part has 32 significant bits: ex * _LN2_HI is exact)
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10


def _atanh_series(u2, n_terms: int):
    """`Σ_{k<n} u^{2k}/(2k+1)` by Horner's rule in `u² = u2` (so `2u·Σ = ln((1+u)/(1−u))`)."""
    s = 1.0 / (2 * n_terms - 1)
    for k in range(n_terms - 2, -1, -1):
        s = s * u2 + 1.0 / (2 * k + 1)
    return s


@jax.custom_jvp
def _two_atanh(u):
    """`2 atanh(u) = ln((1+u)/(1−u))` for `0 ≤ u ≤ 1/3`, float64, to about one ulp: 16 terms
    of its series (truncation below 2e-17 relative). With `u = e/(2+e)` it is `ln(1 + e)`,
    `0 ≤ e ≤ 1`, in multiplications only, so that XLA vectorises it (its `log1p` is a scalar
    library call on the CPU: ~4× the cost of the softplus' `exp`)."""
    return 2.0 * u * _atanh_series(u * u, 16)


@_two_atanh.defjvp
def _two_atanh_jvp(primals, tangents):
    (u,), (du,) = primals, tangents
    return _two_atanh(u), 2.0 * du / (1.0 - u * u)


@jax.custom_jvp
def _log_normal(v):
    """`ln v` for positive, normal float64 `v`, to about one ulp: `v = m 2^k` split from the
    bits, `m ∈ [√½, √2]`, `ln m = 2 atanh((m−1)/(m+1))` in 10 terms (`|u| ≤ 0.172`: truncation
    below 3e-17 relative). Vectorised by XLA, unlike its `log` (scalar calls on the CPU)."""
    bits = jax.lax.bitcast_convert_type(v, jnp.int64)
    k = (bits >> 52) - 1023
    m = jax.lax.bitcast_convert_type((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000,
                                     jnp.float64)  # [1, 2)
    big = m > math.sqrt(2.0)
    m = jnp.where(big, 0.5 * m, m)
    k = jnp.where(big, k + 1, k).astype(jnp.float64)
    u = (m - 1.0) / (m + 1.0)
    return k * _LN2_HI + (2.0 * u * _atanh_series(u * u, 10) + k * _LN2_LO)


@_log_normal.defjvp
def _log_normal_jvp(primals, tangents):  # the bit split has no derivative: d ln v = dv / v
    (v,), (dv,) = primals, tangents
    return _log_normal(v), dv / v


def _smoothed_loads(delta, K, eps, n: float):
    """Contact load `Q = K δ_+^n` and tangent `k = dQ/dδ` with the smoothed ramp
    `δ_+ = ε softplus(δ/ε)` (floored at 1e-200 m), elementwise.

    The softplus and its derivative (the logistic function) share one `exp(−|x|)`, and the
    power shares one `log` (ball, n = 3/2: one `sqrt`); in float64 the `log1p` and the `log`
    are evaluated by the series of :func:`_two_atanh` and :func:`_log_normal` (XLA vectorises
    them; its own are scalar library calls on the CPU). The same values as
    `ε jax.nn.softplus`, `jax.nn.sigmoid` and `**` to round-off."""
    x = jnp.maximum(delta / eps, _X_MIN)
    e = jnp.exp(-jnp.abs(x))
    if jnp.result_type(x) == jnp.float64:
        l1 = _two_atanh(e / (2.0 + e))
        sig = jnp.where(x >= 0.0, 1.0, e) / (1.0 + e)
        log = _log_normal
    else:
        l1, sig, log = jnp.log1p(e), jnp.where(x >= 0.0, 1.0, e) / (1.0 + e), jnp.log
    dp = jnp.maximum(eps * (jnp.maximum(x, 0.0) + l1), _TINY)
    if n == 1.5:
        r = jnp.sqrt(dp)
        return K * dp * r, 1.5 * K * r * sig
    p = jnp.exp((n - 1.0) * log(dp))
    return K * dp * p, n * K * p * sig


def _ring_motion(V, c, s, R):
    """Per element (rows: bearings, columns: elements at `cos, sin ψ = c, s`): the radial
    `r = v_x c + v_y s`, the tilt `τ = θ_y c − θ_x s` and the axial `z = v_z − R τ` (m, rad, m) of
    the relative motion `V` (nb_g, 6)."""
    col = lambda j: V[:, j:j + 1]
    r = col(0) * c + col(1) * s
    tau = col(4) * c - col(3) * s
    return r, tau, col(2) - R * tau


class _PointGroup(eqx.Module):
    """The ball contacts of one or several ball bearings, `(nb_g, Z)` arrays padded to one
    element count (a pad has `K = 0`), for :class:`_ContactTable`.

    Per bearing (`(nb_g, 1)`): `a_r, a_z = A0 cos α0, A0 sin α0` (the curvature-centre
    offsets), `A0`, the pitch radius `R`, clearance `clr`, smoothing `eps`, damping time `beta`.
    """

    cphi: Array  # cos, sin of the element angle at t = 0, (nb_g, Z)
    sphi: Array
    K: Array  # contact constant (0: pad), (nb_g, Z)
    a_r: Array
    a_z: Array
    A0: Array
    R: Array
    clr: Array
    eps: Array
    beta: Array
    index: tuple[int, ...] = eqx.field(static=True)  # the group's bearings in the table

    def loads(self, X, Xd, cw, sw):
        """Loads (nb_g, 6) for the relative motions `X`, `Xd` (nb_g, 6) and the cage rotation
        `cos, sin(ω_c t)` (nb_g, 1)."""
        c = self.cphi * cw - self.sphi * sw
        s = self.sphi * cw + self.cphi * sw
        r, _, z = _ring_motion(X, c, s, self.R)
        rv, _, zv = _ring_motion(Xd, c, s, self.R)
        rr = self.a_r + r - self.clr  # the contact angle follows the approach
        sz = self.a_z + z
        rho = jnp.sqrt(sz**2 + rr**2)
        inv = 1.0 / rho
        ca, sa = rr * inv, sz * inv
        Q, k = _smoothed_loads(rho - self.A0, self.K, self.eps, 1.5)
        w = Q + self.beta * k * (ca * rv + sa * zv)
        wr, wz = w * ca, w * sa
        R = self.R[:, 0]
        F = (jnp.sum(wr * c, axis=1), jnp.sum(wr * s, axis=1), jnp.sum(wz, axis=1),
             R * jnp.sum(wz * s, axis=1), -R * jnp.sum(wz * c, axis=1))
        return jnp.stack(F + (jnp.zeros_like(F[0]),), axis=-1)


class _LineGroup(eqx.Module):
    """The line contacts (roller slices; flanges) of one or several roller bearings,
    `(nb_g, S, Z)` arrays: `S` contacts per roller, padded to one roller count and one contact
    count per roller (a pad has `K = 0`), for :class:`_ContactTable` (the rollers last: XLA
    vectorises along the last axis).

    Contact `k` of a roller at angle `ψ` has the approach
    `δ = a_r,k (r + z_k τ) + a_z,k z − c_r` (:func:`_ring_motion`): a slice at `z_k` along the
    roller has `(a_r, a_z) = (1, 0)`, a flange contact `(0, ±1)`, `z_k = 0`.
    """

    cphi: Array  # cos, sin of the roller angle at t = 0, (nb_g, Z)
    sphi: Array
    K: Array  # contact constant (0: pad), (nb_g, S, Z)
    zk: Array  # per bearing and contact (nb_g, S, 1): slice position along the roller, m
    a_r: Array
    a_z: Array
    R: Array  # per bearing (nb_g, 1)
    clr: Array
    eps: Array
    beta: Array
    index: tuple[int, ...] = eqx.field(static=True)
    exponent: float = eqx.field(static=True)
    axial: bool = eqx.field(static=True)  # False: no flange contact in the group (a_r 1, a_z 0)

    def loads(self, X, Xd, cw, sw):
        """As :meth:`_PointGroup.loads`."""
        c = self.cphi * cw - self.sphi * sw
        s = self.sphi * cw + self.cphi * sw
        r, tau, z = (v[:, None, :] for v in _ring_motion(X, c, s, self.R))
        rv, tauv, zv = (v[:, None, :] for v in _ring_motion(Xd, c, s, self.R))
        zk, clr, eps, beta = self.zk, self.clr[..., None], self.eps[..., None], self.beta[..., None]
        if self.axial:
            a_r, a_z = self.a_r, self.a_z
            delta = a_r * (r + zk * tau) + a_z * z - clr
            dv = a_r * (rv + zk * tauv) + a_z * zv
        else:
            delta, dv = r + zk * tau - clr, rv + zk * tauv
        Q, k = _smoothed_loads(delta, self.K, eps, self.exponent)
        w = Q + beta * k * dv
        # per roller first (over its contacts), then over the rollers
        if self.axial:
            Wr, Wrz, Wz = (jnp.sum(w * a, axis=1) for a in (a_r, a_r * zk, a_z))
        else:
            Wr, Wrz = jnp.sum(w, axis=1), jnp.sum(w * zk, axis=1)
            Wz = None
        M = Wrz if Wz is None else Wrz - self.R * Wz
        Fz = jnp.zeros(c.shape[0]) if Wz is None else jnp.sum(Wz, axis=1)
        F = (jnp.sum(Wr * c, axis=1), jnp.sum(Wr * s, axis=1), Fz,
             -jnp.sum(M * s, axis=1), jnp.sum(M * c, axis=1))
        return jnp.stack(F + (jnp.zeros_like(F[0]),), axis=-1)


def _pad(v, n, value=0.0):
    return jnp.pad(v, [(0, n - v.shape[0])] + [(0, 0)] * (v.ndim - 1), constant_values=value)


class _ContactTable(eqx.Module):
    """Every contact of a tuple of rolling bearings, as groups (ball bearings; roller bearings
    per load–deflection exponent) with per-contact constants: one vectorised evaluation for
    all bearings."""

    groups: tuple[_PointGroup | _LineGroup, ...]
    omega: Array  # cage speeds (nb,)
    order: tuple[int, ...] = eqx.field(static=True)  # bearing i's row in the groups' output

    @classmethod
    def of(cls, bearings) -> _ContactTable:
        f = lambda v: jnp.asarray(v, dtype=float)
        per_b = lambda items, g: jnp.stack([f(g(b)) for _, b in items])[:, None]
        common = lambda items: {"R": per_b(items, lambda b: 0.5 * b.pitch_diameter),
                                "clr": per_b(items, lambda b: b.clearance),
                                "eps": per_b(items, lambda b: b.smoothing),
                                "beta": per_b(items, lambda b: b.damping_time),
                                "index": tuple(i for i, _ in items)}
        kinds: dict[tuple, list] = {}
        for i, b in enumerate(bearings):
            kinds.setdefault((b.kind == "ball", b.exponent), []).append((i, b))
        groups, order = [], []
        for (ball, n_exp), items in kinds.items():
            Zm = max(b.n_elements for _, b in items)
            phi = jnp.stack([_pad(b.psi0 + 2.0 * jnp.pi * jnp.arange(b.n_elements, dtype=float)
                                  / b.n_elements, Zm) for _, b in items])
            if ball:
                K = jnp.stack([_pad(jnp.full(b.n_elements, f(b.K_n)), Zm) for _, b in items])
                groups.append(_PointGroup(
                    cphi=jnp.cos(phi), sphi=jnp.sin(phi), K=K,
                    a_r=per_b(items, lambda b: b.A0 * jnp.cos(b.contact_angle)),
                    a_z=per_b(items, lambda b: b.A0 * jnp.sin(b.contact_angle)),
                    A0=per_b(items, lambda b: b.A0), **common(items)))
            else:
                rows = []  # per bearing: (zk, a_r, a_z, K) of a roller's contacts
                for _, b in items:
                    ns, L = b.n_slices, b.length
                    zk = (jnp.arange(ns, dtype=float) + 0.5) / ns * L - 0.5 * L
                    row = [zk, jnp.ones(ns), jnp.zeros(ns), jnp.full(ns, f(b.K_n) / ns)]
                    if b.flanged:
                        Kf = line_contact_constant(0.25 * b.element_diameter, b.E_eff)
                        row = [jnp.concatenate([v, jnp.asarray(e, dtype=float)])
                               for v, e in zip(row, ([0.0, 0.0], [0.0, 0.0], [1.0, -1.0],
                                                     jnp.stack([Kf, Kf])))]
                    rows.append(row)
                S = max(r[0].shape[0] for r in rows)
                zk, a_r, a_z, Ks = ([_pad(r[k], S) for r in rows] for k in range(4))
                K = jnp.stack([_pad(jnp.broadcast_to(Kb, (b.n_elements, S)), Zm).T
                               for Kb, (_, b) in zip(Ks, items)])
                groups.append(_LineGroup(
                    cphi=jnp.cos(phi), sphi=jnp.sin(phi), K=K, zk=jnp.stack(zk)[..., None],
                    a_r=jnp.stack(a_r)[..., None], a_z=jnp.stack(a_z)[..., None],
                    exponent=n_exp, axial=any(b.flanged for _, b in items), **common(items)))
            order += [i for i, _ in items]
        omega = jnp.stack([f(b.cage_speed) for b in bearings])
        inv = tuple(int(j) for j in np.argsort(np.asarray(order)))
        return cls(groups=tuple(groups), omega=omega, order=inv)

    def loads(self, X, Xd, t):
        """Contact loads of every bearing, (nb, 6), for relative motions `X`, `Xd` (nb, 6)."""
        wt = self.omega * t
        cw, sw = jnp.cos(wt)[:, None], jnp.sin(wt)[:, None]
        F = []
        for g in self.groups:
            a, n = g.index[0], len(g.index)
            # contiguous rows (RollingBearingSet orders its bearings so): a slice, no gather
            idx = slice(a, a + n) if g.index == tuple(range(a, a + n)) else np.asarray(g.index)
            F.append(g.loads(X[idx], Xd[idx], cw[idx], sw[idx]))
        F = jnp.concatenate(F)
        return F if len(self.groups) == 1 and self.order == tuple(range(F.shape[0])) \
            else F[np.asarray(self.order)]


class RollingBearingSet(AbstractNonlinearElement):
    """Every rolling bearing of a model as one nonlinear element (the run-time form).

    The force of each bearing minus its folded linearisation, like
    `jaxgear.gearbox.BearingCoupling`, but all contacts of all bearings are evaluated in one
    vectorised pass (:class:`_ContactTable`) with no matrix products (on the CPU each small
    product costs more than the whole contact evaluation; benchmarks/README.md). The same
    loads as the bearings' own `force` to round-off (tests/test_rolling_fast.py).

    **Fields:** `table` (the contacts), `K0`, `C0` (the folded linearisations, (nb, 6, 6)),
    `K_res` (nb, 6), `dofs` (every bearing's DOFs, in the set's order), `journal`, `bore`
    (where each bearing's journal and bore DOFs sit in `dofs`; bore −1: rigid ground),
    `position` (each row's place in the list the set was made from: the rows are ordered by
    contact group, so that each group reads a contiguous block).
    """

    table: _ContactTable
    K0: Array
    C0: Array
    K_res: Array
    dofs: tuple[int, ...] = eqx.field(static=True)
    journal: tuple[int, ...] = eqx.field(static=True)
    bore: tuple[int, ...] = eqx.field(static=True)
    position: tuple[int, ...] = eqx.field(static=True)

    @classmethod
    def of(cls, bearings) -> RollingBearingSet:
        """The set of `bearings` (each a :class:`RollingBearing` on global DOFs), ordered by
        contact group (ball bearings first; `position[i]`: row `i`'s place in `bearings`)."""
        position = tuple(sorted(range(len(bearings)), key=lambda i: (
            bearings[i].kind != "ball", bearings[i].exponent)))
        bearings = [bearings[i] for i in position]
        dofs = tuple(d for b in bearings for d in b.dofs)
        journal, bore, o = [], [], 0
        for b in bearings:
            journal.append(o)
            bore.append(o + 6 if b.casing_dofs is not None else -1)
            o += len(b.dofs)
        lin = [b.fold_linearisation() for b in bearings]
        return cls(table=_ContactTable.of(tuple(bearings)),
                   K0=jnp.stack([k for k, _ in lin]), C0=jnp.stack([c for _, c in lin]),
                   K_res=jnp.stack([b.K_res for b in bearings]), dofs=dofs,
                   journal=tuple(journal), bore=tuple(bore), position=position)

    def _rel(self, q):
        return jnp.stack([q[j:j + 6] - (q[c:c + 6] if c >= 0 else 0.0)
                          for j, c in zip(self.journal, self.bore)])

    def _remainder(self, t, q, qdot):
        X, Xd = self._rel(q), self._rel(qdot)
        F = self.table.loads(X, Xd, t) + self.K_res * X
        # elementwise products and sums (no matrix products: see the class docstring)
        R = (F - jnp.sum(self.K0 * X[:, None, :], axis=-1)
             - jnp.sum(self.C0 * Xd[:, None, :], axis=-1))
        parts = []
        for i, c in enumerate(self.bore):
            parts.append(-R[i])
            if c >= 0:
                parts.append(R[i])
        return jnp.concatenate(parts)

    def generalized_force(self, t, q, qdot, ramp):
        return self._remainder(t, q, qdot)

    def static_force(self, q):
        return self._remainder(0.0, q, jnp.zeros_like(q))


@eqx.filter_jit
def _linearise_many(b, states):
    return jax.vmap(b.linearise)(states)


def reference_linearisation(b: RollingBearing, load: float) -> tuple[np.ndarray, np.ndarray]:
    """The direction-averaged linearisation of `b` under a reference load (what `K_fold` is).

    The mean of the tangent stiffness (and damping) at six states: the journal displaced
    along ±x, ±y (radially) and ±z (axially) by the clearance plus the deflection at which
    the most loaded element carries `5 load / Z` (Stribeck's maximum element load under a
    radial load `load`). The mean is symmetric in x and y, and positive for the directions
    the bearing carries (an NU bearing has no axial stiffness: that entry stays 0).

    **Arguments:**

    - `b`: the bearing (its `K_fold` is not used).
    - `load`: reference load, N.

    **Returns:** `(K, C)`, 6×6 NumPy arrays.
    """
    Kn = float(b.K_n)
    Z = b.n_elements
    dload = (5.0 * load / Z / Kn) ** (1.0 / b.exponent)
    cr = max(float(b.clearance), 0.0)
    dr = cr + dload
    if b.kind == "ball":
        A0 = float(b.A0)
        a0 = float(b.contact_angle)
        # the axial approach at which every ball is deflected by dload (pure axial state):
        # (A0 sin a0 + z)^2 + (A0 cos a0 - c_r)^2 = (A0 + dload)^2
        s0, r0 = A0 * math.sin(a0), A0 * math.cos(a0) - float(b.clearance)
        dz = math.sqrt(max((A0 + dload) ** 2 - r0**2, 0.0)) - s0
    else:
        dz = cr + dload
    states = np.zeros((6, 6))
    for row, (i, d) in enumerate(((0, dr), (0, -dr), (1, dr), (1, -dr), (2, dz), (2, -dz))):
        states[row, i] = d
    Ks, Cs = _linearise_many(b, jnp.asarray(states))
    K = np.mean(np.asarray(Ks), axis=0)
    C = np.mean(np.asarray(Cs), axis=0)
    return 0.5 * (K + K.T), 0.5 * (C + C.T)


def loaded_model(model: Gearbox, maneuver: AbstractManeuver, *,
                 n_modes: int | None = None) -> Gearbox:
    """`model` linearised at its loaded static state under `maneuver` (the per-maneuver basis).

    Every rolling bearing's folded linearisation (`K_fold`, `C_fold`) becomes its tangent at
    the static equilibrium under `maneuver`, and the Ritz basis is rebuilt from that
    stiffness (`jaxgear.ritz_basis`, the same rule as `jaxgear.build`). The physics is
    unchanged (the split into folded and remainder parts is exact for any constant
    linearisation); what changes is the basis, which now holds the modes of the loaded
    bearings. Worth it where the bearings' stiffness under load differs much from the
    reference linearisation: clearance, large overloads (docs/bearings.md#basis).

    **Arguments:**

    - `model`: the gearbox; `maneuver`: the maneuver whose static state is used.
    - `n_modes`: keep exactly this many basis vectors (the lowest), e.g. the original
      model's `n_modes`, so that models of several maneuvers stack for `vmap` (one
      compilation); None: the basis rule's own count.

    **Returns:** the new :class:`jaxgear.Gearbox`.
    """
    import jax.numpy as jnp

    from .basis import ritz_basis
    from .solve import static_equilibrium

    q = static_equilibrium(model, maneuver)
    z = jnp.zeros_like(q)
    idx = [i for i, b in enumerate(model.bearings) if isinstance(b, RollingBearing)]
    if not idx:
        return model
    lin = []
    for i in idx:
        b = model.bearings[i]
        x, _ = b.relative(q, z)
        K, C = _linearise_jit(b, x)
        lin.append((0.5 * (K + K.T), 0.5 * (C + C.T)))
    m = eqx.tree_at(lambda m: [m.bearings[i].K_fold for i in idx], model, [k for k, _ in lin])
    m = eqx.tree_at(lambda m: [m.bearings[i].C_fold for i in idx], m, [c for _, c in lin])
    Phi, w = ritz_basis(m, m.settings.cutoff_frequency)
    if n_modes is not None:
        if Phi.shape[1] < n_modes:
            raise ValueError(f"loaded_model: n_modes = {n_modes} but the basis rule keeps only "
                             f"{Phi.shape[1]} vectors; raise settings.cutoff_frequency")
        Phi, w = Phi[:, :n_modes], w[:n_modes]
    return eqx.tree_at(lambda m: (m.basis, m.basis_omega), m, (jnp.asarray(Phi), jnp.asarray(w)))


@eqx.filter_jit
def _linearise_jit(b, x):
    return b.linearise(x)
