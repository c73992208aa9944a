r"""Involute gear pair geometry (ISO 21771 conventions), docs/gear-mesh.md.

A :class:`GearPairGeometry` holds the basic data of an external parallel-axis involute gear
pair (cylindrical, spur or helical) as differentiable JAX scalars; everything else — radii,
pitches, contact ratios, the operating quantities at an arbitrary operating centre distance
$a_w$ — is computed on demand by properties and pure module-level functions, so that
`jax.grad`/`jax.vmap` flow through them (docs/gear-mesh.md#time-varying-mesh-stiffness: $a_w(t) = a + \Delta a(t)$ changes
$\alpha_{wt}$, $g_\alpha$, $\varepsilon_\alpha$ and the backlash at every right-hand-side call).

Conventions (SI: m, rad):

- Gear 1 is the pinion (driving gear), gear 2 the wheel. `u = z2/z1`.
- `beta` is the reference helix angle; its sign is the hand of the **pinion**: `beta > 0`
  is a right-hand pinion (and a left-hand wheel), `beta = 0` spur. All magnitudes
  (`eps_beta`, pitches, radii) use $|\beta|$; `beta_b` keeps the sign of `beta`.
- Positions along the transverse line of action (LoA) are roll lengths measured from
  $T_1$, the tangency point of the LoA with the pinion base circle, towards $T_2$ (wheel base
  circle): $\overline{T_1T_2} = a_w \sin\alpha_{wt}$. Active contact runs from $A$ (start,
  wheel tip) to $E$ (end, pinion tip) when the pinion drives.
- Tip radius $r_a = r + m_n (h_a^* + x)$ and root radius $r_f = r - m_n (h_f^* - x)$ from
  the basic rack, unless a drawing's tip or root diameter is given (`d_a1`, `d_f1`, ...;
  e.g. a tip shortened to keep the tip clearance of a shifted pair).
- Backlash figures are the **total** (both-flank) normal backlash $j_{bn}$, measured along
  the flank normal; the mesh element's half-gap is $j_{bn}/2$.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

RealScalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]
AnyLike = float | Float[ArrayLike, "..."]

__all__ = [
    "GearPairGeometry",
    "backlash_change",
    "backlash_change_linear",
    "contact_points",
    "force_components",
    "gear_pair",
    "inverse_involute",
    "involute",
    "operating_helix_angle",
    "operating_normal_pressure_angle",
    "operating_pitch_radii",
    "operating_pressure_angle",
    "overlap_ratio",
    "path_of_contact",
    "tooth_thickness_normal",
    "total_contact_ratio",
    "transverse_contact_ratio",
    "undercut_limit",
    "working_centre_distance",
]


# --------------------------------------------------------------------------------------------
# involute function
# --------------------------------------------------------------------------------------------


def involute(alpha: AnyLike) -> Float[Array, ...]:
    r"""Involute function $\operatorname{inv}\alpha = \tan\alpha - \alpha$.

    **Arguments:**

    - `alpha`: pressure angle, rad (any shape).

    **Returns:** $\operatorname{inv}\alpha$, rad, same shape.
    """
    alpha = jnp.asarray(alpha)
    return jnp.tan(alpha) - alpha


@jax.custom_jvp
def _inverse_involute(inv: Array) -> Array:
    # Newton on f(α) = tan α − α − inv. f is increasing and convex on (0, π/2), and the start
    # α0 = (3 inv)^(1/3) lies above the root (inv α > α³/3), so the iterates decrease
    # monotonically to the root; 30 steps are far more than float64 needs for α < 80°.
    inv = jnp.asarray(inv)
    alpha0 = jnp.minimum(jnp.cbrt(3.0 * inv), 1.5)

    def body(_, a):
        t = jnp.tan(a)
        return a - (t - a - inv) / (t * t)

    return jax.lax.fori_loop(0, 30, body, alpha0)


@_inverse_involute.defjvp
def _inverse_involute_jvp(primals, tangents):
    (inv,), (dinv,) = primals, tangents
    alpha = _inverse_involute(inv)
    # d(inv α)/dα = tan² α  ⇒  dα = d(inv) / tan² α (implicit function theorem); written with
    # jnp so that higher derivatives are correct too.
    return alpha, dinv / jnp.tan(alpha) ** 2


def inverse_involute(inv: AnyLike) -> Float[Array, ...]:
    r"""Inverse of the involute function: $\alpha$ with $\tan\alpha - \alpha = $ `inv`.

    Newton iteration (monotone from $(3\,\mathrm{inv})^{1/3}$); the derivative is given
    exactly by the implicit function theorem, $d\alpha/d(\mathrm{inv}) = 1/\tan^2\alpha$.

    **Arguments:**

    - `inv`: value of the involute function, rad, > 0 (any shape).

    **Returns:** the angle $\alpha \in (0, \pi/2)$, rad, same shape.
    """
    return _inverse_involute(jnp.asarray(inv, dtype=float))


# --------------------------------------------------------------------------------------------
# the pair
# --------------------------------------------------------------------------------------------


class GearPairGeometry(eqx.Module):
    r"""Basic geometry of an external involute gear pair (ISO 21771), docs/gear-mesh.md#pair-geometry.

    Build it with :func:`gear_pair` (which fills the default operating centre distance and
    validates the pair; constructing the Module directly only checks the tooth numbers). All array fields are float scalars (differentiable leaves); the
    tooth numbers are static.

    **Fields:**

    - `m_n`: normal module, m.
    - `alpha_n`: normal pressure angle of the basic rack, rad.
    - `beta`: reference helix angle, rad; sign = hand of the pinion (+ right-hand), 0 = spur.
    - `b`: effective (common) face width, m.
    - `x1`, `x2`: profile shift coefficients, -.
    - `ha`, `hf`: addendum and dedendum coefficients $h_a^*$, $h_f^*$ of the basic rack
      (the tool's addendum is $h_{aP0}^* = h_f^*$), -.
    - `rho_f`: root fillet radius coefficient $\rho_f^*$ (= the tool's tip radius
      coefficient $\rho_{aP0}^*$), -.
    - `a_w`: nominal operating centre distance, m.
    - `z1`, `z2`: numbers of teeth of pinion and wheel (static ints).
    - `d_a1`, `d_a2`: tip diameters as drawn, m, or `None` for the basic rack's
      $2(r + m_n(h_a^* + x))$.
    - `d_f1`, `d_f2`: root diameters as drawn, m, or `None` for $2(r - m_n(h_f^* - x))$.
    """

    m_n: RealScalar
    alpha_n: RealScalar
    beta: RealScalar
    b: RealScalar
    x1: RealScalar
    x2: RealScalar
    ha: RealScalar
    hf: RealScalar
    rho_f: RealScalar
    a_w: RealScalar
    z1: int = eqx.field(static=True)
    z2: int = eqx.field(static=True)
    d_a1: RealScalar | None = None
    d_a2: RealScalar | None = None
    d_f1: RealScalar | None = None
    d_f2: RealScalar | None = None

    def __check_init__(self):
        # The static tooth numbers are always concrete; the array fields are validated by
        # gear_pair(check=True) (direct construction skips those pair checks).
        for name in ("z1", "z2"):
            z = getattr(self, name)
            if isinstance(z, bool) or not isinstance(z, int) or z < 1:
                raise ValueError(f"{name}={z!r} must be an integer number of teeth >= 1")

    # ---- derived quantities (docs/gear-mesh.md#pair-geometry) ----

    @property
    def u(self) -> float:
        """Gear ratio $u = z_2/z_1$, -."""
        return self.z2 / self.z1

    @property
    def m_t(self) -> RealScalar:
        r"""Transverse module $m_t = m_n/\cos\beta$, m."""
        return self.m_n / jnp.cos(self.beta)

    @property
    def alpha_t(self) -> RealScalar:
        r"""Transverse pressure angle, $\tan\alpha_t = \tan\alpha_n/\cos\beta$, rad."""
        return jnp.arctan(jnp.tan(self.alpha_n) / jnp.cos(self.beta))

    @property
    def beta_b(self) -> RealScalar:
        r"""Base helix angle, $\sin\beta_b = \sin\beta\cos\alpha_n$, rad (sign of `beta`)."""
        return jnp.arcsin(jnp.sin(self.beta) * jnp.cos(self.alpha_n))

    @property
    def r1(self) -> RealScalar:
        """Pinion reference radius $r_1 = z_1 m_t/2$, m."""
        return 0.5 * self.z1 * self.m_t

    @property
    def r2(self) -> RealScalar:
        """Wheel reference radius $r_2 = z_2 m_t/2$, m."""
        return 0.5 * self.z2 * self.m_t

    @property
    def rb1(self) -> RealScalar:
        r"""Pinion base radius $r_{b1} = r_1\cos\alpha_t$, m."""
        return self.r1 * jnp.cos(self.alpha_t)

    @property
    def rb2(self) -> RealScalar:
        r"""Wheel base radius $r_{b2} = r_2\cos\alpha_t$, m."""
        return self.r2 * jnp.cos(self.alpha_t)

    @property
    def ra1(self) -> RealScalar:
        """Pinion tip radius: $d_{a1}/2$ if given, else $r_1 + m_n(h_a^* + x_1)$, m."""
        if self.d_a1 is not None:
            return 0.5 * self.d_a1
        return self.r1 + self.m_n * (self.ha + self.x1)

    @property
    def ra2(self) -> RealScalar:
        """Wheel tip radius: $d_{a2}/2$ if given, else $r_2 + m_n(h_a^* + x_2)$, m."""
        if self.d_a2 is not None:
            return 0.5 * self.d_a2
        return self.r2 + self.m_n * (self.ha + self.x2)

    @property
    def rf1(self) -> RealScalar:
        """Pinion root radius: $d_{f1}/2$ if given, else $r_1 - m_n(h_f^* - x_1)$, m."""
        if self.d_f1 is not None:
            return 0.5 * self.d_f1
        return self.r1 - self.m_n * (self.hf - self.x1)

    @property
    def rf2(self) -> RealScalar:
        """Wheel root radius: $d_{f2}/2$ if given, else $r_2 - m_n(h_f^* - x_2)$, m."""
        if self.d_f2 is not None:
            return 0.5 * self.d_f2
        return self.r2 - self.m_n * (self.hf - self.x2)

    @property
    def p_n(self) -> RealScalar:
        r"""Normal pitch $p_n = \pi m_n$, m."""
        return math.pi * self.m_n

    @property
    def p_t(self) -> RealScalar:
        r"""Transverse pitch $p_t = \pi m_t$, m."""
        return math.pi * self.m_t

    @property
    def p_bt(self) -> RealScalar:
        r"""Transverse base pitch $p_{bt} = 2\pi r_b/z = \pi m_t\cos\alpha_t$, m."""
        return math.pi * self.m_t * jnp.cos(self.alpha_t)

    @property
    def p_bn(self) -> RealScalar:
        r"""Normal base pitch $p_{bn} = p_{bt}\cos\beta_b = \pi m_n\cos\alpha_n$, m."""
        return math.pi * self.m_n * jnp.cos(self.alpha_n)

    @property
    def a(self) -> RealScalar:
        """Reference centre distance $a = r_1 + r_2$ (zero-shift), m."""
        return self.r1 + self.r2

    @property
    def eps_beta(self) -> RealScalar:
        r"""Overlap ratio $\varepsilon_\beta = b|\sin\beta|/(\pi m_n)$, -."""
        return overlap_ratio(self)

    @property
    def alpha_wt(self) -> RealScalar:
        r"""Operating transverse pressure angle at the nominal `a_w`, rad."""
        return operating_pressure_angle(self)

    @property
    def eps_alpha(self) -> RealScalar:
        r"""Transverse contact ratio at the nominal `a_w`, -."""
        return transverse_contact_ratio(self)

    @property
    def g_alpha(self) -> RealScalar:
        r"""Length of the path of contact at the nominal `a_w`, m."""
        return path_of_contact(self)


def _aw(geom: GearPairGeometry, a_w: ScalarLike | None) -> Array:
    return geom.a_w if a_w is None else jnp.asarray(a_w, dtype=float)


# --------------------------------------------------------------------------------------------
# operating geometry at a centre distance a_w
# --------------------------------------------------------------------------------------------


def working_centre_distance(geom: GearPairGeometry) -> RealScalar:
    r"""Zero-backlash working centre distance of the pair's tooth thicknesses (ISO 21771).

    $\operatorname{inv}\alpha_{wt} = \operatorname{inv}\alpha_t
    + 2\tan\alpha_n\,(x_1 + x_2)/(z_1 + z_2)$, $a_w = a\cos\alpha_t/\cos\alpha_{wt}$.
    The `a_w` field of `geom` is not used.

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $a_w$, m (equal to $a$ when $x_1 + x_2 = 0$).
    """
    inv_wt = involute(geom.alpha_t) + 2.0 * jnp.tan(geom.alpha_n) * (geom.x1 + geom.x2) / (
        geom.z1 + geom.z2
    )
    alpha_wt = inverse_involute(inv_wt)
    return geom.a * jnp.cos(geom.alpha_t) / jnp.cos(alpha_wt)


def operating_pressure_angle(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Operating transverse pressure angle, $\cos\alpha_{wt} = a\cos\alpha_t / a_w$.

    docs/gear-mesh.md#pair-geometry. Raises (through `eqx.error_if`, also under `jit`) when
    $|\cos\alpha_{wt}| > 1$, i.e. when $a_w$ is smaller than $r_{b1} + r_{b2}$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\alpha_{wt}$, rad.
    """
    a_w = _aw(geom, a_w)
    cos_wt = geom.a * jnp.cos(geom.alpha_t) / a_w
    cos_wt = eqx.error_if(
        cos_wt,
        jnp.abs(cos_wt) > 1.0,
        "operating centre distance a_w is smaller than rb1 + rb2: |cos alpha_wt| > 1 (inside "
        "jaxgear.simulate this means the state diverged: the model is unstable or the solver "
        "settings are too coarse)",
    )
    return jnp.arccos(cos_wt)


def operating_helix_angle(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Helix angle on the operating pitch cylinders, $\tan\beta_w = \tan\beta_b/\cos\alpha_{wt}$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\beta_w$, rad (sign of `beta`).
    """
    return jnp.arctan(jnp.tan(geom.beta_b) / jnp.cos(operating_pressure_angle(geom, a_w)))


def operating_normal_pressure_angle(
    geom: GearPairGeometry, a_w: ScalarLike | None = None
) -> RealScalar:
    r"""Operating normal pressure angle, $\sin\alpha_{wn} = \sin\alpha_{wt}\cos\beta_b$.

    It is the angle between the flank normal $n$ (the LoA direction tilted by $\beta_b$ out
    of the transverse plane) and the tangent plane of the operating pitch cylinders, measured
    in the normal section; $\cos\alpha_{wn}\cos\beta_w = \cos\alpha_{wt}\cos\beta_b$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\alpha_{wn}$, rad.
    """
    return jnp.arcsin(jnp.sin(operating_pressure_angle(geom, a_w)) * jnp.cos(geom.beta_b))


def operating_pitch_radii(
    geom: GearPairGeometry, a_w: ScalarLike | None = None
) -> tuple[RealScalar, RealScalar]:
    r"""Operating pitch radii $r_{wk} = r_{bk}/\cos\alpha_{wt}$ ($r_{w1} + r_{w2} = a_w$).

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** `(rw1, rw2)`, m.
    """
    a_w = _aw(geom, a_w)
    # r_wk = a_w z_k/(z1+z2) is the same as r_bk / cos α_wt, and has no arccos in it.
    rw1 = a_w * geom.z1 / (geom.z1 + geom.z2)
    rw2 = a_w * geom.z2 / (geom.z1 + geom.z2)
    return rw1, rw2


def contact_points(
    geom: GearPairGeometry, a_w: ScalarLike | None = None
) -> tuple[RealScalar, RealScalar, RealScalar]:
    r"""Start and end of active contact on the transverse line of action.

    Roll lengths measured from $T_1$ (tangency point on the pinion base circle) towards
    $T_2$:

    $$s_A = a_w\sin\alpha_{wt} - \sqrt{r_{a2}^2 - r_{b2}^2},\quad
      s_E = \sqrt{r_{a1}^2 - r_{b1}^2},\quad \overline{T_1T_2} = a_w\sin\alpha_{wt}.$$

    $A$ is where the wheel tip starts contact, $E$ where the pinion tip ends it (pinion
    driving); $g_\alpha = s_E - s_A$. The pinion's roll angle at a point $s$ is $s/r_{b1}$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** `(s_A, s_E, L_T1T2)`, m.
    """
    a_w = _aw(geom, a_w)
    # a_w sin α_wt = sqrt(a_w² − (rb1 + rb2)²): no arccos, smooth in a_w.
    rb_sum = geom.rb1 + geom.rb2
    arg = a_w * a_w - rb_sum * rb_sum
    arg = eqx.error_if(
        arg, arg < 0.0, "operating centre distance a_w is smaller than rb1 + rb2 (inside "
        "jaxgear.simulate this means the state diverged: the model is unstable or the solver "
        "settings are too coarse)"
    )
    L = jnp.sqrt(arg)
    s_E = jnp.sqrt(geom.ra1**2 - geom.rb1**2)
    s_A = L - jnp.sqrt(geom.ra2**2 - geom.rb2**2)
    return s_A, s_E, L


def path_of_contact(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Length of the path of contact (docs/gear-mesh.md#pair-geometry).

    $g_\alpha = \sqrt{r_{a1}^2 - r_{b1}^2} + \sqrt{r_{a2}^2 - r_{b2}^2} - a_w\sin\alpha_{wt}$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $g_\alpha$, m.
    """
    s_A, s_E, _ = contact_points(geom, a_w)
    return s_E - s_A


def transverse_contact_ratio(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Transverse contact ratio $\varepsilon_\alpha = g_\alpha / p_{bt}$ (docs/gear-mesh.md#pair-geometry).

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\varepsilon_\alpha$, -.
    """
    return path_of_contact(geom, a_w) / geom.p_bt


def overlap_ratio(geom: GearPairGeometry) -> RealScalar:
    r"""Overlap ratio $\varepsilon_\beta = b|\sin\beta|/(\pi m_n)$ (docs/gear-mesh.md#pair-geometry).

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $\varepsilon_\beta$, - (0 for spur).
    """
    return geom.b * jnp.abs(jnp.sin(geom.beta)) / (math.pi * geom.m_n)


def total_contact_ratio(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Total contact ratio $\varepsilon_\gamma = \varepsilon_\alpha + \varepsilon_\beta$.

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $\varepsilon_\gamma$, -.
    """
    return transverse_contact_ratio(geom, a_w) + overlap_ratio(geom)


def backlash_change(
    geom: GearPairGeometry, da: ScalarLike, a_w: ScalarLike | None = None
) -> RealScalar:
    r"""Exact change of the total normal backlash when the centre distance changes by `da`.

    docs/gear-mesh.md. With fixed tooth thicknesses, the circumferential backlash on the operating
    pitch circle is $j_{wt} = p_{wt} - s_{wt1} - s_{wt2}$ with
    $s_{wtk} = 2r_{wk}(s_{tk}/(2r_k) + \operatorname{inv}\alpha_t - \operatorname{inv}\alpha_{wt})$,
    so the transverse backlash along the LoA is
    $j_{bt} = j_{wt}\cos\alpha_{wt} = \mathrm{const} + 2(r_{b1} + r_{b2})\operatorname{inv}\alpha_{wt}$
    and the normal backlash $j_{bn} = j_{bt}\cos\beta_b$. Hence

    $$\Delta j_{bn} = 2 (r_{b1} + r_{b2}) \cos\beta_b
      \left[\operatorname{inv}\alpha_{wt}(a_w + \Delta a) - \operatorname{inv}\alpha_{wt}(a_w)\right],$$

    whose linearisation is $2\,\Delta a\sin\alpha_{wt}\cos\beta_b$
    (:func:`backlash_change_linear`).

    **Arguments:**

    - `geom`: the pair.
    - `da`: centre-distance change $\Delta a$, m (> 0 opens the gap).
    - `a_w`: the centre distance it changes from, m; default `geom.a_w`.

    **Returns:** $\Delta j_{bn}$, m (total, both flanks; the half-gap changes by half).
    """
    a_w = _aw(geom, a_w)
    da = jnp.asarray(da, dtype=float)
    inv0 = involute(operating_pressure_angle(geom, a_w))
    inv1 = involute(operating_pressure_angle(geom, a_w + da))
    return 2.0 * (geom.rb1 + geom.rb2) * jnp.cos(geom.beta_b) * (inv1 - inv0)


def backlash_change_linear(
    geom: GearPairGeometry, da: ScalarLike, a_w: ScalarLike | None = None
) -> RealScalar:
    r"""Linearised change of total normal backlash, $2\,\Delta a\sin\alpha_{wt}\cos\beta_b$.

    docs/gear-mesh.md.

    **Arguments:**

    - `geom`: the pair.
    - `da`: centre-distance change, m.
    - `a_w`: the centre distance it changes from, m; default `geom.a_w`.

    **Returns:** $\Delta j_{bn}$, m.
    """
    da = jnp.asarray(da, dtype=float)
    alpha_wt = operating_pressure_angle(geom, a_w)
    return 2.0 * da * jnp.sin(alpha_wt) * jnp.cos(geom.beta_b)


def force_components(
    geom: GearPairGeometry, F_n: AnyLike, a_w: ScalarLike | None = None
) -> tuple[Float[Array, ...], Float[Array, ...], Float[Array, ...]]:
    r"""Tangential, radial and axial components of the normal mesh force (docs/gear-mesh.md).

    The normal force acts along the flank normal $n$, whose transverse part lies along the
    line of action (at $\alpha_{wt}$ to the common tangent of the operating pitch circles)
    and which is tilted by $\beta_b$ out of the transverse plane. So, exactly,

    $$F_T = F_n\cos\beta_b\cos\alpha_{wt} = F_n\cos\alpha_{wn}\cos\beta_w,\quad
      F_r = F_n\cos\beta_b\sin\alpha_{wt} = F_n\sin\alpha_{wn},\quad
      F_a = F_n\sin\beta_b = F_n\cos\alpha_{wn}\sin\beta_w,$$

    i.e. the textbook $(\alpha, \beta)$ of docs/gear-mesh.md#mesh-force are the **operating normal pressure angle** $\alpha_{wn}$
    and the **operating helix angle** $\beta_w$ (at the operating pitch cylinder, where the
    tangential force makes the torque $F_T r_w$). Using the operating angles keeps
    $F_T r_{w1}$ equal to the pinion torque at any centre distance.

    **Arguments:**

    - `geom`: the pair.
    - `F_n`: normal mesh force, N (any shape).
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** `(F_T, F_r, F_a)`, N; `F_a` carries the sign of `beta`.
    """
    F_n = jnp.asarray(F_n, dtype=float)
    alpha_wt = operating_pressure_angle(geom, a_w)
    cb = jnp.cos(geom.beta_b)
    return F_n * cb * jnp.cos(alpha_wt), F_n * cb * jnp.sin(alpha_wt), F_n * jnp.sin(geom.beta_b)


def tooth_thickness_normal(
    geom: GearPairGeometry, r: ScalarLike, gear: int
) -> RealScalar:
    r"""Normal tooth thickness (arc) of gear 1 or 2 at radius `r` (zero-backlash rack).

    ISO 21771: $s_t = m_t(\pi/2 + 2x\tan\alpha_n)$ on the reference circle,
    $s_{yt} = 2r_y(s_t/(2r) + \operatorname{inv}\alpha_t - \operatorname{inv}\alpha_{yt})$ with
    $\cos\alpha_{yt} = r_b/r_y$, and $s_{yn} = s_{yt}\cos\beta_y$,
    $\tan\beta_y = (r_y/r)\tan\beta$.

    **Arguments:**

    - `geom`: the pair.
    - `r`: radius, m, $\ge r_b$.
    - `gear`: 1 (pinion) or 2 (wheel).

    **Returns:** normal tooth thickness $s_{yn}$, m.
    """
    if gear not in (1, 2):
        raise ValueError(f"gear={gear!r} must be 1 (pinion) or 2 (wheel)")
    x = geom.x1 if gear == 1 else geom.x2
    r_ref = geom.r1 if gear == 1 else geom.r2
    r_b = geom.rb1 if gear == 1 else geom.rb2
    r = jnp.asarray(r, dtype=float)
    s_t = geom.m_t * (0.5 * math.pi + 2.0 * x * jnp.tan(geom.alpha_n))
    alpha_y = jnp.arccos(r_b / r)
    s_yt = 2.0 * r * (s_t / (2.0 * r_ref) + involute(geom.alpha_t) - involute(alpha_y))
    beta_y = jnp.arctan(r / r_ref * jnp.tan(geom.beta))
    return s_yt * jnp.cos(beta_y)


def undercut_limit(geom: GearPairGeometry, gear: int) -> tuple[RealScalar, RealScalar]:
    r"""Theoretical and practical undercut limits of the profile shift of gear 1 or 2.

    Theoretical limit (DIN 3960 / ISO 21771, rack-type tool with addendum
    $h_{aP0}^* = h_f^*$ and tip radius $\rho_{aP0}^* = \rho_f^*$):

    $$x_{min} = h_{aP0}^* - \rho_{aP0}^*(1 - \sin\alpha_n) - \frac{z\sin^2\alpha_t}{2\cos\beta}.$$

    Practical limit (slight undercut that does not harm the active flank, Niemann/Winter,
    Roloff/Matek: practical minimum tooth number $z' = \tfrac56 z_{min}$, e.g. 14 instead of
    17 for 20° spur teeth): the same with the effective tool addendum scaled by 5/6,

    $$x'_{min} = \tfrac56\left[h_{aP0}^* - \rho_{aP0}^*(1 - \sin\alpha_n)\right]
      - \frac{z\sin^2\alpha_t}{2\cos\beta}.$$

    **Arguments:**

    - `geom`: the pair.
    - `gear`: 1 (pinion) or 2 (wheel).

    **Returns:** `(x_min, x_min_practical)`, -.
    """
    if gear not in (1, 2):
        raise ValueError(f"gear={gear!r} must be 1 (pinion) or 2 (wheel)")
    z = geom.z1 if gear == 1 else geom.z2
    h_eff = geom.hf - geom.rho_f * (1.0 - jnp.sin(geom.alpha_n))
    zterm = z * jnp.sin(geom.alpha_t) ** 2 / (2.0 * jnp.cos(geom.beta))
    return h_eff - zterm, 5.0 / 6.0 * h_eff - zterm


# --------------------------------------------------------------------------------------------
# construction and validation
# --------------------------------------------------------------------------------------------


def _is_concrete(*xs) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def gear_pair(
    *,
    m_n: ScalarLike,
    alpha_n: ScalarLike,
    beta: ScalarLike,
    z1: int,
    z2: int,
    b: ScalarLike,
    x1: ScalarLike = 0.0,
    x2: ScalarLike = 0.0,
    ha: ScalarLike = 1.0,
    hf: ScalarLike = 1.25,
    rho_f: ScalarLike = 0.38,
    a_w: ScalarLike | None = None,
    d_a1: ScalarLike | None = None,
    d_a2: ScalarLike | None = None,
    d_f1: ScalarLike | None = None,
    d_f2: ScalarLike | None = None,
    check: bool = True,
) -> GearPairGeometry:
    r"""Build (and validate) the geometry of an external involute gear pair (ISO 21771).

    docs/gear-mesh.md#pair-geometry. All inputs SI; angles in rad.

    **Arguments:**

    - `m_n`: normal module, m.
    - `alpha_n`: normal pressure angle, rad, $0 < \alpha_n < 45°$.
    - `beta`: reference helix angle, rad, $|\beta| < 45°$; sign = hand of the pinion
      (+ right-hand), 0 = spur.
    - `z1`, `z2`: numbers of teeth of pinion and wheel, ≥ 1.
    - `b`: effective face width, m, > 0.
    - `x1`, `x2`: profile shift coefficients, -.
    - `ha`, `hf`: addendum / dedendum coefficients, -.
    - `rho_f`: root fillet radius coefficient, -.
    - `a_w`: nominal operating centre distance, m. Default: $a = r_1 + r_2$ when
      $x_1 + x_2 = 0$, otherwise the zero-backlash working centre distance
      (:func:`working_centre_distance`).
    - `d_a1`, `d_a2`: tip diameters as drawn (e.g. with tip shortening), m; default `None`:
      $2(r + m_n(h_a^* + x))$ from the basic rack.
    - `d_f1`, `d_f2`: root diameters as drawn, m; default `None`: $2(r - m_n(h_f^* - x))$.
    - `check`: validate the pair (needs concrete values; skipped automatically when an input
      is a JAX tracer, e.g. inside `jit`/`vmap`). Checks, in this order: input ranges
      ($z \ge 1$, $m_n > 0$, $\alpha_n$, $\beta$, $b > 0$, $h_a^*, h_f^* > 0$,
      $\rho_f^* \ge 0$, given diameters finite with $d_f < d_a$), the centre distance
      ($|\cos\alpha_{wt}| \le 1$, tip/root clearance
      $a_w - r_{a1} - r_{f2} \ge 0$ and mirror), tips outside the base circles, undercut of
      either gear ($x < x'_{min}$, :func:`undercut_limit`), pointed teeth (normal tip
      thickness $s_{an} < 0.2\,m_n$), interference ($s_A < 0$: the wheel tip reaches beyond
      the pinion's interference point $T_1$; $s_E > \overline{T_1T_2}$: the mirror), and
      $\varepsilon_\alpha < 1$.

    **Returns:** a :class:`GearPairGeometry`.

    **Raises:** `ValueError` naming the field and the bad value.
    """
    if check:
        if not isinstance(z1, int) or isinstance(z1, bool) or z1 < 1:
            raise ValueError(f"z1={z1!r} must be an integer number of teeth >= 1")
        if not isinstance(z2, int) or isinstance(z2, bool) or z2 < 1:
            raise ValueError(f"z2={z2!r} must be an integer number of teeth >= 1")
    z1, z2 = int(z1), int(z2)
    f = lambda v: jnp.asarray(v, dtype=float)
    geom = GearPairGeometry(
        m_n=f(m_n),
        alpha_n=f(alpha_n),
        beta=f(beta),
        b=f(b),
        x1=f(x1),
        x2=f(x2),
        ha=f(ha),
        hf=f(hf),
        rho_f=f(rho_f),
        a_w=f(0.0),
        z1=z1,
        z2=z2,
        d_a1=None if d_a1 is None else f(d_a1),
        d_a2=None if d_a2 is None else f(d_a2),
        d_f1=None if d_f1 is None else f(d_f1),
        d_f2=None if d_f2 is None else f(d_f2),
    )
    concrete = _is_concrete(m_n, alpha_n, beta, b, x1, x2, ha, hf, rho_f, a_w, d_a1, d_a2,
                            d_f1, d_f2)
    if check and concrete:
        _check_inputs(geom)
    if a_w is None:
        if concrete and float(geom.x1 + geom.x2) == 0.0:
            a_w_val = geom.a
        else:
            a_w_val = working_centre_distance(geom)
    else:
        a_w_val = f(a_w)
    geom = eqx.tree_at(lambda g: g.a_w, geom, a_w_val)
    if check and concrete:
        _check_pair(geom)
    return geom


def _check_inputs(g: GearPairGeometry) -> None:
    m_n, alpha_n, beta, b = float(g.m_n), float(g.alpha_n), float(g.beta), float(g.b)
    if not m_n > 0.0:
        raise ValueError(f"m_n={m_n!r} m: the normal module must be > 0")
    if not 0.0 < alpha_n < math.pi / 4:
        raise ValueError(
            f"alpha_n={alpha_n!r} rad ({math.degrees(alpha_n):.4g} deg): the normal pressure "
            "angle must be in (0, 45 deg) (angles are in rad)"
        )
    if not abs(beta) < math.pi / 4:
        raise ValueError(
            f"beta={beta!r} rad ({math.degrees(beta):.4g} deg): |beta| must be < 45 deg "
            "(angles are in rad)"
        )
    if not b > 0.0:
        raise ValueError(f"b={b!r} m: the face width must be > 0")
    for name in ("ha", "hf"):
        v = float(getattr(g, name))
        if not v > 0.0:
            raise ValueError(f"{name}={v!r}: the addendum/dedendum coefficient must be > 0")
    if not float(g.rho_f) >= 0.0:
        raise ValueError(f"rho_f={float(g.rho_f)!r}: the root fillet coefficient must be >= 0")
    for name in ("x1", "x2"):
        v = float(getattr(g, name))
        if not math.isfinite(v):
            raise ValueError(f"{name}={v!r}: the profile shift coefficient must be finite")
    for name in ("d_a1", "d_a2", "d_f1", "d_f2"):
        v = getattr(g, name)
        if v is not None and not (math.isfinite(float(v)) and float(v) > 0.0):
            raise ValueError(f"{name}={float(v)!r} m: a given tip/root diameter must be > 0")
    for k in (1, 2):
        ra, rf = float(getattr(g, f"ra{k}")), float(getattr(g, f"rf{k}"))
        if not rf < ra:
            raise ValueError(
                f"gear {k}: root diameter d_f{k}={2 * rf!r} m must be smaller than the tip "
                f"diameter d_a{k}={2 * ra!r} m"
            )


def _check_pair(g: GearPairGeometry) -> None:
    a_w, a = float(g.a_w), float(g.a)
    rb1, rb2, ra1, ra2 = float(g.rb1), float(g.rb2), float(g.ra1), float(g.ra2)
    rf1, rf2, m_n = float(g.rf1), float(g.rf2), float(g.m_n)
    if not (math.isfinite(a_w) and a_w > 0.0):
        raise ValueError(f"a_w = {a_w * 1e3:.4g} mm: the operating centre distance must be > 0")
    cos_wt = a * math.cos(float(g.alpha_t)) / a_w
    if abs(cos_wt) > 1.0:
        raise ValueError(
            f"a_w = {a_w * 1e3:.4g} mm gives |cos alpha_wt| = {abs(cos_wt):.6g} > 1: the "
            f"operating centre distance must be >= rb1 + rb2 = {(rb1 + rb2) * 1e3:.4g} mm"
        )
    for k, (ra, rf_other) in enumerate(((ra1, rf2), (ra2, rf1)), start=1):
        c = a_w - ra - rf_other
        if c < 0.0:
            raise ValueError(
                f"a_w = {a_w * 1e3:.4g} mm: tip of gear {k} (ra{k} = {ra * 1e3:.4g} mm) hits the "
                f"root of the mating gear: tip/root clearance c = {c * 1e3:.4g} mm < 0"
            )
    for k, (ra, rb) in enumerate(((ra1, rb1), (ra2, rb2)), start=1):
        if not ra > rb:
            raise ValueError(
                f"x{k}={float(getattr(g, f'x{k}'))!r}: tip radius ra{k}={ra!r} m is inside the "
                f"base circle rb{k}={rb!r} m"
            )
    for k in (1, 2):
        x = float(getattr(g, f"x{k}"))
        x_min, x_prac = (float(v) for v in undercut_limit(g, k))
        if x < x_prac:
            name = "pinion" if k == 1 else "wheel"
            raise ValueError(
                f"{name} undercut: x{k}={x!r} < x_min={x_prac:.4f} (practical limit; "
                f"theoretical x_min={x_min:.4f}) for z{k}={getattr(g, f'z{k}')}: increase x{k}"
                " or the number of teeth"
            )
    for k, ra in ((1, ra1), (2, ra2)):
        s_an = float(tooth_thickness_normal(g, ra, k))
        if not s_an >= 0.2 * m_n:
            raise ValueError(
                f"pointed teeth: gear {k} normal tip thickness s_an{k}={s_an!r} m "
                f"({s_an / m_n:.4g} m_n) < 0.2 m_n (x{k}={float(getattr(g, f'x{k}'))!r}): "
                f"reduce x{k} or ha"
            )
    s_A, s_E, L = (float(v) for v in contact_points(g))
    if s_A < 0.0:
        raise ValueError(
            f"interference: wheel tip (ra2={ra2!r} m) reaches beyond the pinion interference "
            f"point T1: start of active contact s_A={s_A!r} m < 0 (z1={g.z1}, "
            f"x1={float(g.x1)!r}, x2={float(g.x2)!r})"
        )
    if s_E > L:
        raise ValueError(
            f"interference: pinion tip (ra1={ra1!r} m) reaches beyond the wheel interference "
            f"point T2: end of active contact s_E={s_E!r} m > T1T2={L!r} m (z2={g.z2}, "
            f"x1={float(g.x1)!r}, x2={float(g.x2)!r})"
        )
    eps_alpha = (s_E - s_A) / float(g.p_bt)
    if eps_alpha < 1.0:
        raise ValueError(
            f"transverse contact ratio eps_alpha={eps_alpha:.4g} < 1: the pair cannot transmit "
            f"motion continuously (a_w={a_w!r} m, ha={float(g.ha)!r}); reduce a_w or increase "
            "ha or the numbers of teeth"
        )
