r"""Bearing life as a differentiable metric (docs/bearings.md#life).

- **ISO 281 basic rating life** ``L10 = (C/P)^p`` (10⁶ revolutions; ``p = 3`` ball,
  ``10/3`` roller), in hours ``L10h = 10⁶ L10 / (60 n)``. The dynamic equivalent load
  ``P = X F_r + Y F_a`` (:func:`equivalent_load`) uses the ISO 281 factors; the switch at
  ``F_a/F_r = e`` is a logistic blend of width ``5 %`` of `e`, so the life is smooth. For a
  time-varying load the mean equivalent load ``P_m = (mean P^p)^{1/p}`` (constant speed: the
  time mean is the mean over revolutions).
- **Life from the internal load distribution** (:func:`distribution_life`, in the spirit of
  ISO/TS 16281): the element loads ``Q_j`` give the equivalent element load of the rotating
  inner ring ``Q_ei = (mean_j Q_j^{w_i})^{1/w_i}`` and of the stationary outer ring
  ``Q_eo = (mean_j Q_j^{w_o})^{1/w_o}`` (Lundberg–Palmgren: ``w = 3, 10/3`` ball,
  ``4, 4.5`` roller), ring lives ``∝ Q_e^{−p}``, combined
  ``L = (L_i^{−e} + L_o^{−e})^{−1/e}`` (``e = 10/9`` ball, ``9/8`` roller). The result is
  normalised so that the reference distribution of ISO 281 (zero clearance, pure radial
  load, Stribeck's ``cos^{n} ψ`` zone) gives exactly ``(C/F_r)^p``: ``L10r`` then carries the
  effect of clearance, preload, tilt and the combined loads on the load zone. Simplification
  (stated in docs/bearings.md): both rings get the same element rating (the standard's
  ring rating ratio, the contact-angle terms and the life modification factors are not
  modelled).
- **Mission life**: Palmgren–Miner over segments with time fractions ``u_k``,
  ``1/L = Σ u_k / L_k`` (:func:`mission_life`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .gearbox import Gearbox, model_bearings
from .maneuver import AbstractManeuver
from .rolling import RollingBearing

if TYPE_CHECKING:
    from .solve import Response

__all__ = [
    "ISO281_DEEP_GROOVE",
    "distribution_life",
    "equivalent_load",
    "life_metrics",
    "mission_life",
    "rating_life",
    "static_life",
]

#: ISO 281:2007 Table 3, single-row radial deep-groove ball bearings, normal clearance:
#: f0 Fa/C0, e, Y (X = 0.56 above e, 1 below)
ISO281_DEEP_GROOVE = (
    (0.172, 0.345, 0.689, 1.03, 1.38, 2.07, 3.45, 5.17, 6.89),
    (0.19, 0.22, 0.26, 0.28, 0.30, 0.34, 0.38, 0.42, 0.44),
    (2.30, 1.99, 1.71, 1.55, 1.45, 1.31, 1.15, 1.04, 1.00),
)
#: ISO 281 Table 3, single-row angular-contact ball bearings: contact angle (deg), e, X, Y
ISO281_ANGULAR = ((25.0, 30.0, 40.0), (0.68, 0.80, 1.14), (0.41, 0.39, 0.35),
                  (0.87, 0.76, 0.57))
_SWITCH_WIDTH = 0.05  # of e: the logistic blend of the e switch
_TINY_LOAD = 1e-9  # N: keeps F_r, F_a differentiable at 0


def _components(F):
    Fr = jnp.sqrt(F[..., 0] ** 2 + F[..., 1] ** 2 + _TINY_LOAD**2)
    Fa = jnp.sqrt(F[..., 2] ** 2 + _TINY_LOAD**2)
    return Fr, Fa


def equivalent_load(b: RollingBearing, F: Float[Array, "... 6"], *,
                    width: float = _SWITCH_WIDTH) -> Float[Array, ...]:
    """ISO 281 dynamic equivalent load `P = X F_r + Y F_a`, N, with a smoothed `e` switch.

    Deep-groove ball bearings (`α_0 < 20°`): `e`, `Y` interpolated in `f0 F_a/C0` from
    :data:`ISO281_DEEP_GROOVE`, `X = 0.56`; angular-contact (`α_0 ≥ 20°`): `e`, `X`, `Y`
    interpolated in `α_0` from :data:`ISO281_ANGULAR`; roller bearings (NU): `P = F_r`.
    Below `e`, `P = F_r`. The switch is `w = sigmoid((F_a/F_r − e)/(width e))`,
    `P = (1 − w) F_r + w (X F_r + Y F_a)`; `width → 0` gives the standard's step.

    **Arguments:** `b`: the bearing; `F`: bearing load(s) `F_b`, N, shape `(..., 6)`;
    `width`: switch width as a fraction of `e`.

    **Returns:** `P`, N, shape `F.shape[:-1]`.
    """
    Fr, Fa = _components(F)
    if b.kind == "roller":
        return Fr
    alpha = b.contact_angle
    xdg, edg, ydg = (jnp.asarray(v) for v in ISO281_DEEP_GROOVE)
    rel = b.f0 * Fa / b.C0
    e_dg, Y_dg = jnp.interp(rel, xdg, edg), jnp.interp(rel, xdg, ydg)
    aa, ea, xa, ya = (jnp.asarray(v) for v in ISO281_ANGULAR)
    adeg = jnp.rad2deg(alpha)
    e_ac, X_ac, Y_ac = jnp.interp(adeg, aa, ea), jnp.interp(adeg, aa, xa), jnp.interp(adeg, aa, ya)
    ac = adeg >= 20.0
    e = jnp.where(ac, e_ac, e_dg)
    X = jnp.where(ac, X_ac, 0.56)
    Y = jnp.where(ac, Y_ac, Y_dg)
    w = jax.nn.sigmoid((Fa / Fr - e) / (width * e))
    return (1.0 - w) * Fr + w * (X * Fr + Y * Fa)


def rating_life(b: RollingBearing, P: Float[ArrayLike, ...]) -> Float[Array, ...]:
    """ISO 281 basic rating life `L10 = (C/P)^p`, 10⁶ revolutions."""
    return (b.C / P) ** b.life_exponent


def _hours(b: RollingBearing, L_mrev):
    rev_per_s = jnp.abs(b.shaft_speed) / (2.0 * jnp.pi)
    return L_mrev * 1e6 / (3600.0 * rev_per_s)


def _mean_equivalent(b: RollingBearing, P: Float[Array, " T"]) -> Float[Array, ""]:
    p = b.life_exponent
    return jnp.mean(P**p) ** (1.0 / p)


def _ring_exponents(kind: str):
    # (w_inner rotating, w_outer stationary, ring combination exponent e)
    return (3.0, 10.0 / 3.0, 10.0 / 9.0) if kind == "ball" else (4.0, 4.5, 9.0 / 8.0)


def _combined(Qi, Qo, p, e):
    # ring lives ∝ Q_e^{-p}; L = (L_i^{-e} + L_o^{-e})^{-1/e}
    return (Qi ** (p * e) + Qo ** (p * e)) ** (-1.0 / e)


def _reference_ratio(kind: str, Z: int) -> float:
    """`L(ref distribution at F_r = C)` in the units of :func:`_combined` per `C^{-p}`."""
    from scipy.integrate import quad

    n = 1.5 if kind == "ball" else 10.0 / 9.0
    wi, wo, e = _ring_exponents(kind)
    p = 3.0 if kind == "ball" else 10.0 / 3.0
    J = lambda w: quad(lambda s: np.cos(s) ** (n * w), -np.pi / 2, np.pi / 2)[0] / (2 * np.pi)
    Jr = J((n + 1.0) / n)  # (1/2π)∫ cos^{n} ψ cos ψ dψ: F_r = Z Q_max J_r (0.2288 ball)
    Qmax = 1.0 / (Z * Jr)  # per unit F_r
    Qi, Qo = Qmax * J(wi) ** (1 / wi), Qmax * J(wo) ** (1 / wo)
    return float((Qi ** (p * e) + Qo ** (p * e)) ** (-1.0 / e))


def distribution_life(b: RollingBearing, x: Float[Array, "T 6"], ts: Float[Array, " T"]
                      ) -> Float[Array, ""]:
    """Life from the element loads (module docstring), hours.

    **Arguments:** `b`: the bearing; `x`: relative journal displacement at each sample,
    `(T, 6)`; `ts`: sample times, s (the cage positions).

    **Returns:** `L10r`, h: `1/L10r = mean_t 1/L(t)` (Palmgren–Miner over the window).
    """
    Q = jax.vmap(b.element_loads)(x, ts)  # (T, Z)
    wi, wo, e = _ring_exponents(b.kind)
    p = b.life_exponent
    Qi = jnp.mean(Q**wi, axis=1) ** (1.0 / wi)
    Qo = jnp.mean(Q**wo, axis=1) ** (1.0 / wo)
    ref = _reference_ratio(b.kind, b.n_elements)
    # L(t) in 10^6 rev: (L(Q)/L_ref(F_r = 1)) C^p; (1/L) averaged over the window
    inv = ref / (_combined(Qi, Qo, p, e) * b.C**p)
    return _hours(b, 1.0 / jnp.mean(inv))


def _bearing_metrics(b: RollingBearing, F, x, ts) -> dict[str, Array]:
    P = equivalent_load(b, F)
    L10 = rating_life(b, _mean_equivalent(b, P))
    stress = jax.vmap(b.contact_stress)(x, ts)
    return {"L10h": _hours(b, L10), "L10r": distribution_life(b, x, ts),
            "contact_stress_max": jnp.max(stress)}


def life_metrics(model: Gearbox, res: Response) -> dict[str, Float[Array, ""]]:
    """Life metrics of every rolling bearing of `model` from a response `res`.

    `bearing{i}_L10h` (ISO 281, mean equivalent load over the window, h),
    `bearing{i}_L10r` (from the element loads, h), `bearing{i}_contact_stress_max` (the
    largest Hertz pressure of any element over the window, Pa); `i` is the 1-based
    bearing number. Linear bearings have no life metrics.

    **Arguments:** `model`: the :class:`jaxgear.Gearbox`; `res`: its :class:`jaxgear.Response`.

    **Returns:** dict name -> scalar.
    """
    out = {}
    for i, b in enumerate(model_bearings(model), start=1):
        if not isinstance(b, RollingBearing):
            continue
        x, _ = b.relative(res.q, res.qdot)
        m = _bearing_metrics(b, res.bearing_loads[:, i - 1, :], x, res.ts)
        out.update({f"bearing{i}_{k}": v for k, v in m.items()})
    return out


def static_life(model: Gearbox, maneuver: AbstractManeuver) -> dict[str, Float[Array, ""]]:
    """:func:`life_metrics` at the static equilibrium under `maneuver` (no dynamics).

    The loads are the static bearing loads, the element loads those at the cage position of
    t = 0 (the static equilibrium's). Differentiable through the static equilibrium.
    """
    from .solve import static_equilibrium

    q = static_equilibrium(model, maneuver)
    z = jnp.zeros_like(q)
    out = {}
    t = jnp.zeros(1)
    for i, b in enumerate(model_bearings(model), start=1):
        if not isinstance(b, RollingBearing):
            continue
        x, _ = b.relative(q, z)
        F = b.force(x, jnp.zeros(6), 0.0)
        m = _bearing_metrics(b, F[None, :], x[None, :], t)
        out.update({f"bearing{i}_{k}": v for k, v in m.items()})
    return out


def mission_life(model: Gearbox,
                 segments: Sequence[tuple[str, AbstractManeuver, float]], *,
                 dynamic: bool = False, **settings) -> dict[str, Float[Array, ""]]:
    """Life over a mission profile by Palmgren–Miner, h, per rolling bearing.

    **Arguments:**

    - `model`: the gearbox.
    - `segments`: `[(name, maneuver, duration_h), ...]` (e.g. takeoff, climb, 3 g turns,
      cruise); the durations set the time fractions `u_k`.
    - `dynamic`: False (default): each segment's life at its static equilibrium
      (:func:`static_life`); True: from a simulated response (:func:`life_metrics`, the
      `settings` passed to `jaxgear.simulate`).

    **Returns:** dict with `bearing{i}_L10h_mission`, `bearing{i}_L10r_mission` (h), and
    per segment `{name}.bearing{i}_L10h`, `{name}.bearing{i}_L10r`.
    """
    if not segments:
        raise ValueError("mission_life: segments is empty; give [(name, maneuver, hours), ...]")
    hours = []
    per = []
    for k, seg in enumerate(segments):
        if len(seg) != 3:
            raise ValueError(f"mission_life: segments[{k}] = {seg!r}: expected (name, maneuver, hours)")
        name, man, h = seg
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ValueError(f"mission_life: segments[{k}] ({name!r}) duration = {h!r}: "
                             "must be a finite number of hours > 0")
        if dynamic:
            from .solve import simulate

            m = life_metrics(model, simulate(model, man, **settings))
        else:
            m = static_life(model, man)
        hours.append(float(h))
        per.append((name, m))
    total = sum(hours)
    out: dict[str, Array] = {}
    keys = [k for k in per[0][1] if k.endswith(("_L10h", "_L10r"))]
    for key in keys:
        inv = sum((h / total) / m[key] for h, (_, m) in zip(hours, per))
        out[f"{key}_mission"] = 1.0 / inv
    for name, m in per:
        out.update({f"{name}.{k}": m[k] for k in keys})
    return out
