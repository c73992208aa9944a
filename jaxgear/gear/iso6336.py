r"""ISO 6336 cross-checks: mesh stiffness (ISO 6336-1, method B) and nominal contact stress
(ISO 6336-2), docs/gear-mesh.md.

These are the standard's simplified relations, used to cross-check the potential-energy
mesh stiffness (`gear/stiffness.py`) and the Hertzian contact stress (`gear/contact.py`).
Everything is SI at the interface; the standard's own units (N/(mm·µm), N/mm², mm) appear
only inside, where the empirical coefficients need them.

Sources (clause numbers of ISO 6336-1:2019 / ISO 6336-2:2019; the same relations are in
the 2006 editions):

- ISO 6336-1 §9.3 (method B) single stiffness $c'$ and mesh stiffness $c_{\gamma\alpha}$,
  $c_{\gamma\beta}$: $q'$ polynomial (Table 9 coefficients $C_1\ldots C_9$), $C_M = 0.8$,
  gear blank factor $C_R$, basic rack factor $C_B$, the $E/E_{st}$ correction.
- ISO 6336-2 §5 $\sigma_{H0}$, §6.1 zone factor $Z_H$, §7 elasticity factor $Z_E$, §8 contact
  ratio factor $Z_\varepsilon$, §9 helix angle factor $Z_\beta$.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .geometry import (
    GearPairGeometry,
    operating_pressure_angle,
    overlap_ratio,
    transverse_contact_ratio,
)

RealScalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]
AnyLike = float | Float[ArrayLike, "..."]

__all__ = [
    "E_STEEL",
    "NU_STEEL",
    "Q_COEFFICIENTS",
    "IsoMeshStiffness",
    "basic_rack_factor",
    "contact_ratio_factor",
    "elasticity_factor",
    "gear_blank_factor",
    "helix_angle_factor",
    "helix_angle_factor_din3990",
    "mesh_stiffness_iso",
    "sigma_H0",
    "single_stiffness_theoretical",
    "tangential_load",
    "virtual_numbers_of_teeth",
    "zone_factor",
]

#: Young's modulus of steel used by ISO 6336-1 for $c'$ ($E_{st}$ = 206 000 N/mm²), Pa.
E_STEEL = 206.0e9
#: Poisson's ratio of steel (ISO 6336-2 §7), -.
NU_STEEL = 0.3
#: ISO 6336-1 Table 9 (method B): $C_1 \ldots C_9$ of $q'$ in mm·µm/N.
Q_COEFFICIENTS = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)

# 1 N/(mm·µm) = 1 N / (1e-3 m · 1e-6 m) = 1e9 N/m² (stiffness per unit face width).
_N_PER_MM_UM = 1e9


class IsoMeshStiffness(eqx.Module):
    r"""ISO 6336-1 method B stiffness values of a gear pair (all SI).

    **Fields:**

    - `c_th`: theoretical single stiffness $c'_{th} = 1/q'$ (steel), N/m per m of face width
      (N/m²).
    - `c_prime`: single stiffness $c' = c'_{th} C_M C_R C_B \cos\beta\,(E/E_{st})$, N/m².
    - `c_gamma_alpha`: mesh stiffness $c_{\gamma\alpha} = c'(0.75\varepsilon_\alpha + 0.25)$,
      N/m² — the mean mesh stiffness per unit face width.
    - `c_gamma_beta`: $c_{\gamma\beta} = 0.85\,c_{\gamma\alpha}$, N/m² (used by ISO for the
      face load factor).
    - `k_single`: $c' b$, N/m (maximum stiffness of one tooth pair over the face width).
    - `k_mean`: $c_{\gamma\alpha} b$, N/m — the mean mesh stiffness of the pair.
    """

    c_th: RealScalar
    c_prime: RealScalar
    c_gamma_alpha: RealScalar
    c_gamma_beta: RealScalar
    k_single: RealScalar
    k_mean: RealScalar


def virtual_numbers_of_teeth(geom: GearPairGeometry) -> tuple[RealScalar, RealScalar]:
    r"""Virtual numbers of teeth used by ISO 6336-1 method B, exact form.

    $$z_n = \frac{z}{\cos^2\beta_b\cos\beta}$$

    (ISO 6336-1 §9.3.2; the approximation $z/\cos^3\beta$ overestimates $z_n$ by the factor
    $\cos^2\beta_b/\cos^2\beta$, about 1 % at $\beta$ = 15°, which raises $c'$ by about 0.16 %).

    **Arguments:**

    - `geom`: the pair.

    **Returns:** `(zn1, zn2)`, -.
    """
    c = jnp.cos(geom.beta_b) ** 2 * jnp.cos(geom.beta)
    return geom.z1 / c, geom.z2 / c


def single_stiffness_theoretical(geom: GearPairGeometry) -> RealScalar:
    r"""Theoretical single stiffness $c'_{th} = 1/q'$ of solid steel spur-equivalent teeth.

    ISO 6336-1 §9.3.2 (method B):

    $$\frac{1}{q'} = \Big[C_1 + \frac{C_2}{z_{n1}} + \frac{C_3}{z_{n2}} + C_4 x_1
      + C_5\frac{x_1}{z_{n1}} + C_6 x_2 + C_7\frac{x_2}{z_{n2}} + C_8 x_1^2 + C_9 x_2^2\Big]^{-1}$$

    with $q'$ in mm·µm/N (coefficients `Q_COEFFICIENTS`). Valid for external gears,
    $-0.5 \le x_1 + x_2 \le 2$.

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $c'_{th}$, N/m² (N/m per m of face width).
    """
    C1, C2, C3, C4, C5, C6, C7, C8, C9 = Q_COEFFICIENTS
    zn1, zn2 = virtual_numbers_of_teeth(geom)
    x1, x2 = geom.x1, geom.x2
    q = (
        C1
        + C2 / zn1
        + C3 / zn2
        + C4 * x1
        + C5 * x1 / zn1
        + C6 * x2
        + C7 * x2 / zn2
        + C8 * x1**2
        + C9 * x2**2
    )
    return _N_PER_MM_UM / q


def basic_rack_factor(geom: GearPairGeometry) -> RealScalar:
    r"""Basic rack factor $C_B$ (ISO 6336-1 §9.3.5).

    $C_B = [1 + 0.5(1.2 - h_{fP}/m_n)]\,[1 - 0.02(20° - \alpha_n)]$ with $\alpha_n$ in
    degrees and $h_{fP}/m_n$ = `geom.hf` (both gears are cut from the same basic rack, so
    $C_B = (C_{B1} + C_{B2})/2 = C_{B1}$). $C_B = 0.975$ for the 20°/1.25 rack.

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $C_B$, -.
    """
    alpha_deg = geom.alpha_n * (180.0 / math.pi)
    return (1.0 + 0.5 * (1.2 - geom.hf)) * (1.0 - 0.02 * (20.0 - alpha_deg))


def gear_blank_factor(b_s_over_b: ScalarLike = 1.0, s_R_over_m_n: ScalarLike = 1.0) -> RealScalar:
    r"""Gear blank factor $C_R$ (ISO 6336-1 §9.3.3).

    $C_R = 1 + \ln(b_s/b) / (5\,e^{s_R/(5 m_n)})$ for webbed blanks with web thickness
    $b_s$ and rim thickness $s_R$ ($0.2 \le b_s/b \le 1.2$, $s_R/m_n \ge 1$); $C_R = 1$ for solid
    disc gears ($b_s/b = 1$).

    **Arguments:**

    - `b_s_over_b`: web thickness / face width, -.
    - `s_R_over_m_n`: rim thickness / normal module, -.

    **Returns:** $C_R$, -.

    **Raises:** `ValueError` for concrete values outside the standard's range.
    """
    if isinstance(b_s_over_b, (int, float)) and not 0.2 <= b_s_over_b <= 1.2:
        raise ValueError(
            f"b_s_over_b={b_s_over_b!r}: web thickness / face width must be in [0.2, 1.2] "
            "(ISO 6336-1 gear blank factor C_R)"
        )
    if isinstance(s_R_over_m_n, (int, float)) and not s_R_over_m_n >= 1.0:
        raise ValueError(
            f"s_R_over_m_n={s_R_over_m_n!r}: rim thickness / normal module must be >= 1 "
            "(ISO 6336-1 gear blank factor C_R)"
        )
    bs = jnp.asarray(b_s_over_b, dtype=float)
    sr = jnp.asarray(s_R_over_m_n, dtype=float)
    return 1.0 + jnp.log(bs) / (5.0 * jnp.exp(sr / 5.0))


def mesh_stiffness_iso(
    geom: GearPairGeometry,
    *,
    E: ScalarLike = E_STEEL,
    C_M: ScalarLike = 0.8,
    C_R: ScalarLike = 1.0,
    a_w: ScalarLike | None = None,
) -> IsoMeshStiffness:
    r"""ISO 6336-1 method B single and mesh stiffness of the pair (docs/gear-mesh.md#time-varying-mesh-stiffness cross-check).

    $$c' = c'_{th}\,C_M C_R C_B \cos\beta\,\frac{E}{E_{st}},\qquad
      c_{\gamma\alpha} = c'(0.75\,\varepsilon_\alpha + 0.25),\qquad
      c_{\gamma\beta} = 0.85\,c_{\gamma\alpha}$$

    (ISO 6336-1 §9.3.1, eqs. for $c'$ and $c_\gamma$; $E/E_{st}$ correction of §9.3.1 for
    materials other than steel, $E_{st}$ = 206 GPa; for two different materials pass
    $E = 2E_1E_2/(E_1 + E_2)$). The relations are those for a specific load
    $F_t K_A/b \ge 100$ N/mm; the standard's reduction of $c'$ for lighter loads is not
    applied here.

    **Arguments:**

    - `geom`: the pair.
    - `E`: Young's modulus of the gear material, Pa.
    - `C_M`: correction factor (theory vs. measurement), 0.8 per ISO 6336-1 §9.3.2.
    - `C_R`: gear blank factor (:func:`gear_blank_factor`), 1 for solid gears.
    - `a_w`: operating centre distance for $\varepsilon_\alpha$, m; default `geom.a_w`.

    **Returns:** an :class:`IsoMeshStiffness` (per unit face width in N/m², times `b` in N/m).
    """
    E = jnp.asarray(E, dtype=float)
    c_th = single_stiffness_theoretical(geom)
    c_prime = c_th * C_M * C_R * basic_rack_factor(geom) * jnp.cos(geom.beta) * (E / E_STEEL)
    eps_alpha = transverse_contact_ratio(geom, a_w)
    c_ga = c_prime * (0.75 * eps_alpha + 0.25)
    c_gb = 0.85 * c_ga
    return IsoMeshStiffness(
        c_th=c_th,
        c_prime=c_prime,
        c_gamma_alpha=c_ga,
        c_gamma_beta=c_gb,
        k_single=c_prime * geom.b,
        k_mean=c_ga * geom.b,
    )


# --------------------------------------------------------------------------------------------
# ISO 6336-2: nominal contact stress
# --------------------------------------------------------------------------------------------


def tangential_load(geom: GearPairGeometry, T1: AnyLike) -> Float[Array, ...]:
    r"""Nominal tangential load on the reference circle, $F_t = 2000\,T_1/d_1$ (N·m, mm),
    i.e. $F_t = T_1/r_1$ in SI (ISO 6336-1 §6).

    **Arguments:**

    - `geom`: the pair.
    - `T1`: pinion torque, N·m.

    **Returns:** $F_t$, N.
    """
    return jnp.asarray(T1, dtype=float) / geom.r1


def zone_factor(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Zone factor (ISO 6336-2 §6.1), exact form with the operating pressure angle.

    $$Z_H = \sqrt{\frac{2\cos\beta_b\cos\alpha_{wt}}{\cos^2\alpha_t\sin\alpha_{wt}}}$$

    ($Z_H = 2.495$ for spur, 20°, $x_1 + x_2 = 0$).

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $Z_H$, -.
    """
    alpha_wt = operating_pressure_angle(geom, a_w)
    return jnp.sqrt(
        2.0
        * jnp.cos(geom.beta_b)
        * jnp.cos(alpha_wt)
        / (jnp.cos(geom.alpha_t) ** 2 * jnp.sin(alpha_wt))
    )


def elasticity_factor(
    E1: ScalarLike = E_STEEL,
    nu1: ScalarLike = NU_STEEL,
    E2: ScalarLike = E_STEEL,
    nu2: ScalarLike = NU_STEEL,
) -> RealScalar:
    r"""Elasticity factor (ISO 6336-2 §7), in √Pa.

    $$Z_E = \sqrt{\frac{1}{\pi\left[(1-\nu_1^2)/E_1 + (1-\nu_2^2)/E_2\right]}}$$

    (189.8 √(N/mm²) = 189.8e3 √Pa for steel/steel, E = 206 GPa, ν = 0.3).

    **Arguments:**

    - `E1`, `E2`: Young's moduli, Pa.
    - `nu1`, `nu2`: Poisson's ratios, -.

    **Returns:** $Z_E$, √Pa.
    """
    E1, nu1, E2, nu2 = (jnp.asarray(v, dtype=float) for v in (E1, nu1, E2, nu2))
    return jnp.sqrt(1.0 / (math.pi * ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)))


def contact_ratio_factor(geom: GearPairGeometry, a_w: ScalarLike | None = None) -> RealScalar:
    r"""Contact ratio factor $Z_\varepsilon$ (ISO 6336-2 §8).

    $$Z_\varepsilon = \begin{cases}
      \sqrt{\frac{4-\varepsilon_\alpha}{3}(1-\varepsilon_\beta)
            + \frac{\varepsilon_\beta}{\varepsilon_\alpha}}, & \varepsilon_\beta < 1\\
      \sqrt{1/\varepsilon_\alpha}, & \varepsilon_\beta \ge 1
    \end{cases}$$

    (the spur case $\varepsilon_\beta = 0$ gives $\sqrt{(4-\varepsilon_\alpha)/3}$; the two
    branches meet continuously at $\varepsilon_\beta = 1$).

    **Arguments:**

    - `geom`: the pair.
    - `a_w`: operating centre distance, m; default `geom.a_w`.

    **Returns:** $Z_\varepsilon$, -.
    """
    eps_a = transverse_contact_ratio(geom, a_w)
    eps_b = jnp.minimum(overlap_ratio(geom), 1.0)
    return jnp.sqrt((4.0 - eps_a) / 3.0 * (1.0 - eps_b) + eps_b / eps_a)


def helix_angle_factor(geom: GearPairGeometry) -> RealScalar:
    r"""Helix angle factor of ISO 6336-2:2006/2019 §9, $Z_\beta = 1/\sqrt{\cos\beta}$.

    (DIN 3990 and ISO 6336-2:1996 used $\sqrt{\cos\beta}$:
    :func:`helix_angle_factor_din3990`.)

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $Z_\beta$, -.
    """
    return 1.0 / jnp.sqrt(jnp.cos(geom.beta))


def helix_angle_factor_din3990(geom: GearPairGeometry) -> RealScalar:
    r"""Helix angle factor of DIN 3990-2 / ISO 6336-2:1996, $Z_\beta = \sqrt{\cos\beta}$.

    **Arguments:**

    - `geom`: the pair.

    **Returns:** $Z_\beta$, -.
    """
    return jnp.sqrt(jnp.cos(geom.beta))


def sigma_H0(
    geom: GearPairGeometry,
    F_t: AnyLike,
    E1: ScalarLike = E_STEEL,
    E2: ScalarLike = E_STEEL,
    nu1: ScalarLike = NU_STEEL,
    nu2: ScalarLike = NU_STEEL,
    *,
    a_w: ScalarLike | None = None,
    Z_beta: ScalarLike | None = None,
    Z_eps: ScalarLike | None = None,
) -> Float[Array, ...]:
    r"""Nominal contact stress at the pitch point (ISO 6336-2 §5, docs/gear-mesh.md#contact-stress).

    $$\sigma_{H0} = Z_H Z_E Z_\varepsilon Z_\beta\sqrt{\frac{F_t}{d_1 b}\frac{u+1}{u}}$$

    with $d_1$ the pinion reference diameter and $F_t$ the tangential load on it
    (:func:`tangential_load`).

    **Arguments:**

    - `geom`: the pair.
    - `F_t`: nominal tangential load, N (any shape).
    - `E1`, `E2`: Young's moduli, Pa; `nu1`, `nu2`: Poisson's ratios.
    - `a_w`: operating centre distance, m; default `geom.a_w`.
    - `Z_beta`: override of the helix angle factor; default :func:`helix_angle_factor`
      (ISO 6336-2:2019, $1/\sqrt{\cos\beta}$).
    - `Z_eps`: override of the contact ratio factor; default :func:`contact_ratio_factor`.

    **Returns:** $\sigma_{H0}$, Pa.
    """
    F_t = jnp.asarray(F_t, dtype=float)
    Z_H = zone_factor(geom, a_w)
    Z_E = elasticity_factor(E1, nu1, E2, nu2)
    Z_e = contact_ratio_factor(geom, a_w) if Z_eps is None else jnp.asarray(Z_eps, dtype=float)
    Z_b = helix_angle_factor(geom) if Z_beta is None else jnp.asarray(Z_beta, dtype=float)
    u = geom.u
    d1 = 2.0 * geom.r1
    return Z_H * Z_E * Z_e * Z_b * jnp.sqrt(F_t / (d1 * geom.b) * (u + 1.0) / u)
