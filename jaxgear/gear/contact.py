r"""Hertzian contact stress of the gear mesh (docs/gear-mesh.md#contact-stress).

The flanks at the operating pitch point are modelled as two cylinders in line contact: in
the **normal section** their radii of curvature are
$\rho_k = r_{wk}\sin\alpha_{wt}/\cos\beta_b$ (transverse involute radius
$r_{bk}\tan\alpha_{wt} = r_{wk}\sin\alpha_{wt}$, divided by $\cos\beta_b$ for the normal
section — the same reduction that ISO 6336-2 uses to derive $Z_H$). The line load is the
normal force divided by the **instantaneous total length of the contact lines**, computed
from the mesh phase in the plane of action (pure JAX, differentiable, with a smoothing width
for the entry and exit of tooth pairs).

Conventions (SI): forces in N, lengths in m, stresses in Pa. The mesh phase is in mesh cycles
($z_1\Omega_1 t/2\pi$, docs/gear-mesh.md#time-varying-mesh-stiffness). Plane-of-action coordinates: roll length $s$ along
the transverse line of action from $T_1$ (see :mod:`jaxgear.gear.geometry`) and face-width
coordinate $w \in [0, b]$ from the front face.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .geometry import (
    GearPairGeometry,
    contact_points,
    operating_pitch_radii,
    operating_pressure_angle,
    overlap_ratio,
    transverse_contact_ratio,
)
from .iso6336 import E_STEEL, NU_STEEL, contact_ratio_factor

RealScalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]
AnyLike = float | Float[ArrayLike, "..."]

__all__ = [
    "contact_line_length",
    "default_n_pairs",
    "effective_modulus",
    "hertz_line_contact_stress",
    "iso_contact_line_length",
    "mean_contact_line_length",
    "mesh_contact_stress",
    "reduced_radius_at_pitch_point",
]


def effective_modulus(
    E1: ScalarLike, nu1: ScalarLike, E2: ScalarLike, nu2: ScalarLike
) -> RealScalar:
    r"""Effective (contact) modulus $E^*$, $1/E^* = (1-\nu_1^2)/E_1 + (1-\nu_2^2)/E_2$.

    **Arguments:**

    - `E1`, `E2`: Young's moduli, Pa.
    - `nu1`, `nu2`: Poisson's ratios, -.

    **Returns:** $E^*$, Pa (= $E/(2(1-\nu^2))$ for equal materials).
    """
    E1, nu1, E2, nu2 = (jnp.asarray(v, dtype=float) for v in (E1, nu1, E2, nu2))
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def hertz_line_contact_stress(
    F_n: AnyLike,
    L_contact: AnyLike,
    rho_red: AnyLike,
    E1: AnyLike = E_STEEL,
    nu1: AnyLike = NU_STEEL,
    E2: AnyLike = E_STEEL,
    nu2: AnyLike = NU_STEEL,
) -> Float[Array, ...]:
    r"""Maximum Hertzian pressure of two cylinders in line contact.

    $$p_0 = \sqrt{\frac{F_n E^*}{\pi L \rho_{red}}},\qquad
      \frac{1}{E^*} = \frac{1-\nu_1^2}{E_1} + \frac{1-\nu_2^2}{E_2},\qquad
      \rho_{red} = \frac{\rho_1\rho_2}{\rho_1 + \rho_2}$$

    (Johnson, *Contact Mechanics*, §4.2; docs/gear-mesh.md#contact-stress). Broadcasts over array inputs.

    **Arguments:**

    - `F_n`: normal load, N, ≥ 0.
    - `L_contact`: length of the contact line(s) carrying `F_n`, m, > 0.
    - `rho_red`: reduced radius of curvature in the plane normal to the contact line, m.
    - `E1`, `E2`: Young's moduli, Pa; `nu1`, `nu2`: Poisson's ratios, -.

    **Returns:** $p_0 = \sigma_H$, Pa.
    """
    F_n = jnp.asarray(F_n, dtype=float)
    L = jnp.asarray(L_contact, dtype=float)
    rho = jnp.asarray(rho_red, dtype=float)
    E_star = effective_modulus(E1, nu1, E2, nu2)
    return jnp.sqrt(F_n * E_star / (math.pi * L * rho))


def reduced_radius_at_pitch_point(
    geom: GearPairGeometry, a_w: ScalarLike | None = None
) -> RealScalar:
    r"""Reduced radius of curvature of the flanks at the operating pitch point, normal section.

    $$\rho_k = \frac{r_{wk}\sin\alpha_{wt}}{\cos\beta_b},\qquad
      \rho_{red} = \frac{\rho_1\rho_2}{\rho_1 + \rho_2}
      = \frac{a_w\sin\alpha_{wt}}{\cos\beta_b}\,\frac{u}{(1+u)^2}.$$

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\rho_{red}$, m.
    """
    rw1, rw2 = operating_pitch_radii(geom, a_w)
    sin_wt = jnp.sin(operating_pressure_angle(geom, a_w))
    cb = jnp.cos(geom.beta_b)
    rho1 = rw1 * sin_wt / cb
    rho2 = rw2 * sin_wt / cb
    return rho1 * rho2 / (rho1 + rho2)


def mean_contact_line_length(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Mean total length of the contact lines over a mesh cycle, $L_m = b\varepsilon_\alpha/\cos\beta_b$.

    The contact lines are parallel lines in the plane of action, inclined at $\beta_b$ and
    $p_{bt}\cos\beta_b$ apart; swept uniformly across the zone of action ($g_\alpha \times b$)
    their mean total length is area / spacing $= g_\alpha b/(p_{bt}\cos\beta_b)$ —
    **exact for any $\varepsilon_\beta$**, spur included ($b\varepsilon_\alpha$). It is the
    length that ISO 6336-2 uses for $\varepsilon_\beta \ge 1$ ($Z_\varepsilon^2 = 1/\varepsilon_\alpha$);
    for $\varepsilon_\beta < 1$ the standard's interpolated $Z_\varepsilon$ corresponds to a
    shorter effective length (:func:`iso_contact_line_length`), reflecting the minimum rather
    than the mean.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $L_m$, m.
    """
    return geom.b * transverse_contact_ratio(geom, a_w) / jnp.cos(geom.beta_b)


def iso_contact_line_length(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Effective contact-line length implied by ISO 6336-2, $L_{ISO} = b/(Z_\varepsilon^2\cos\beta_b)$.

    Hertz line contact with this length, the normal force $F_n = F_t/(\cos\alpha_t\cos\beta_b)$
    and :func:`reduced_radius_at_pitch_point` reproduces
    $Z_H Z_E Z_\varepsilon\sqrt{F_t(u+1)/(d_1 b u)}$ exactly (ISO 6336-2 §5–8). Equals
    :func:`mean_contact_line_length` for $\varepsilon_\beta \ge 1$; for spur gears it is
    $3b/(4-\varepsilon_\alpha)$; for $0 < \varepsilon_\beta < 1$ it uses the standard's
    interpolation of $Z_\varepsilon$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $L_{ISO}$, m.
    """
    Z_eps = contact_ratio_factor(geom, a_w)
    return geom.b / (Z_eps**2 * jnp.cos(geom.beta_b))


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def default_n_pairs(geom: GearPairGeometry) -> int:
    r"""Static bound on the number of tooth pairs in contact, $\lceil\varepsilon_\alpha + \varepsilon_\beta\rceil + 1$.

    Needs concrete values (call it at build time and pass the result as `n_pairs` to
    :func:`contact_line_length` under `jit`); the +1 leaves room for centre-distance changes.

    **Arguments:**

    - `geom`: the pair (concrete).

    **Returns:** the bound, int.
    """
    if not _is_concrete(geom):
        raise ValueError(
            "n_pairs=None needs a concrete geometry: compute default_n_pairs(geom) at build "
            "time and pass n_pairs=... (a static int) when geom is traced"
        )
    eps_g = float(transverse_contact_ratio(geom)) + float(overlap_ratio(geom))
    return math.ceil(eps_g) + 1


def contact_line_length(
    geom: GearPairGeometry,
    phase: ScalarLike,
    a_w: ScalarLike | None = None,
    *,
    eps: ScalarLike | None = None,
    n_pairs: int | None = None,
) -> RealScalar:
    r"""Instantaneous total length of the contact lines at mesh phase `phase`.

    In the plane of action the contact line of tooth pair $j$ is
    $s = s_j + (w - b/2)\tan|\beta_b|$, $0 \le w \le b$ (the slices of docs/gear-mesh.md#time-varying-mesh-stiffness, each
    shifted along the path by $z\tan\beta_b$, $z = w - b/2$ from the face-width centre), with

    $$s_j = r_{b1}\tan\alpha_{wt0} + r_{b1}\left[\alpha_{wt}(a_w) - \alpha_{wt0}\right]
      + (\varphi + j)\,p_{bt},\qquad \alpha_{wt0} = \alpha_{wt}(a_{w0}),\ a_{w0} = $ `geom.a_w`.

    **Phase convention** (the same origin as `gear/stiffness.py`): phase 0 is the instant at
    which, at the nominal centre distance, a tooth pair touches at the operating pitch point
    $C$ ($s_C = r_{b1}\tan\alpha_{wt}$) in the mid-face section; increasing phase moves the
    contacts from $A$ to $E$ (pinion driving). The phase is tied to the pinion's rotation:
    the roll length of a pinion flank at a fixed pinion angle is
    $r_{b1}(\theta_1 - \theta_{T_1})$ (angles in the rotation sense), and when the centre
    distance grows the line of action gets steeper and $T_1$ turns *against* the rotation
    sense by $\Delta\alpha_{wt}$, so the contacts move by $+r_{b1}\Delta\alpha_{wt}$ (towards
    the pinion tip), while the active zone $[s_A, s_E]$ follows $a_w$.

    The contact line inside the zone has face-width extent
    $\Delta w_j = |[s_j^-, s_j^- + b t] \cap [s_A, s_E]| / t$, $t = \tan|\beta_b|$,
    $s_j^- = s_j - bt/2$, and length $\Delta w_j/\cos\beta_b$; the interval measure is written
    with ramps, $R(s_E - s_j^-) - R(s_E - s_j^- - bt) - R(s_A - s_j^-) + R(s_A - s_j^- - bt)$,
    and for spur teeth ($t \to 0$) tends to $b\,[H(s_E - s_j) - H(s_A - s_j)]$.

    **Smoothing:** with `eps` > 0 the ramp is $R_\varepsilon(x) = \varepsilon\,\mathrm{softplus}(x/\varepsilon)$
    (the exact ramp convolved with a logistic density of scale ε), so the result is smooth in
    phase and $a_w$, converges to the exact length as ε → 0 (error $\le$ ε·ln 2 per corner),
    and has **exactly the same cycle mean** $b\varepsilon_\alpha/\cos\beta_b$. `eps=0.0` gives
    the exact, piecewise-linear (helical) or piecewise-constant (spur) length.

    **Arguments:**

    - `geom`: the pair.
    - `phase`: mesh phase, mesh cycles (scalar).
    - `a_w`: operating centre distance, m; default `geom.a_w`.
    - `eps`: smoothing width along the path of contact, m; default `0.005 p_bt`.
    - `n_pairs`: static bound on the number of pairs in contact (:func:`default_n_pairs`);
      required when `geom` is traced.

    **Returns:** total contact-line length, m.
    """
    if n_pairs is None:
        n_pairs = default_n_pairs(geom)
    if not (isinstance(n_pairs, int) and n_pairs >= 1):
        raise ValueError(f"n_pairs={n_pairs!r} must be an int >= 1")
    p_bt = geom.p_bt
    if eps is None:
        eps = 0.005 * p_bt
    exact = isinstance(eps, (int, float)) and float(eps) == 0.0
    if isinstance(eps, (int, float)) and float(eps) < 0.0:
        raise ValueError(f"eps={eps!r} m: the smoothing width must be >= 0")
    eps = jnp.asarray(eps, dtype=float)

    if exact:
        ramp = lambda x: jnp.maximum(x, 0.0)
        step = lambda x: jnp.where(x > 0.0, 1.0, 0.0)
    else:
        ramp = lambda x: eps * jax.nn.softplus(x / eps)
        step = lambda x: jax.nn.sigmoid(x / eps)

    s_A, s_E, _ = contact_points(geom, a_w)
    alpha_wt0 = operating_pressure_angle(geom)
    d_alpha = operating_pressure_angle(geom, a_w) - alpha_wt0
    cb = jnp.cos(geom.beta_b)
    bt = geom.b * jnp.abs(jnp.tan(geom.beta_b))  # spread of a contact line along the path
    # front-face (w = 0) position of the pair that is at C in the mid-face section at phase 0
    s_ref = geom.rb1 * (jnp.tan(alpha_wt0) + d_alpha) - 0.5 * bt

    phase = jnp.asarray(phase, dtype=float)
    frac = phase - jnp.floor(phase)
    j = jnp.arange(-n_pairs - 1, n_pairs + 2, dtype=float)
    s_j = s_ref + (frac + j) * p_bt  # front-face positions, shape (2 n_pairs + 3,)

    helical = bt > 1e-6 * p_bt
    bt_safe = jnp.where(helical, bt, 1.0)
    # fraction of the face width inside the active zone, per pair
    frac_hel = (
        ramp(s_E - s_j) - ramp(s_E - s_j - bt) - ramp(s_A - s_j) + ramp(s_A - s_j - bt)
    ) / bt_safe
    frac_spur = step(s_E - s_j - 0.5 * bt) - step(s_A - s_j - 0.5 * bt)
    frac_in = jnp.where(helical, frac_hel, frac_spur)
    return geom.b / cb * jnp.sum(frac_in)


def mesh_contact_stress(
    geom: GearPairGeometry,
    F_n: ScalarLike,
    phase: ScalarLike,
    a_w: ScalarLike | None = None,
    *,
    E1: ScalarLike = E_STEEL,
    nu1: ScalarLike = NU_STEEL,
    E2: ScalarLike = E_STEEL,
    nu2: ScalarLike = NU_STEEL,
    eps: ScalarLike | None = None,
    n_pairs: int | None = None,
) -> RealScalar:
    r"""Hertzian contact stress of the mesh at one instant (docs/gear-mesh.md#contact-stress).

    $\sigma_H(t) = \sqrt{|F_n| E^*/(\pi L(t)\rho_{red}(a_w))}$ with $L(t)$ from
    :func:`contact_line_length` and $\rho_{red}$ from :func:`reduced_radius_at_pitch_point`;
    the load is assumed shared evenly along the contact lines. $|F_n|$: the stress on
    whichever flank carries the load (a negative $F_n$ loads the back flanks); the gradient is
    taken as 0 at $F_n = 0$.

    **Arguments:**

    - `geom`: the pair.
    - `F_n`: normal mesh force, N (scalar).
    - `phase`: mesh phase, mesh cycles.
    - `a_w`: operating centre distance, m; default `geom.a_w`.
    - `E1`, `nu1`, `E2`, `nu2`: elastic constants, Pa and -.
    - `eps`, `n_pairs`: as in :func:`contact_line_length`.

    **Returns:** $\sigma_H$, Pa.
    """
    F_n = jnp.abs(jnp.asarray(F_n, dtype=float))
    L = contact_line_length(geom, phase, a_w, eps=eps, n_pairs=n_pairs)
    rho = reduced_radius_at_pitch_point(geom, a_w)
    loaded = F_n > 0.0
    F_safe = jnp.where(loaded, F_n, 1.0)
    sigma = hertz_line_contact_stress(F_safe, L, rho, E1, nu1, E2, nu2)
    return jnp.where(loaded, sigma, 0.0)
