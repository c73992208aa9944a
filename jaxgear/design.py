r"""Gradient-based design optimisation over bounded parameters (docs/api/gradients.md).

The design variables are named parameters of :mod:`jaxgear.sensitivity` (bearing stiffnesses,
disk masses, density scale, ...) inside box bounds $[l_j, u_j]$, $0 < l_j < u_j$. The
optimiser works on unconstrained $z$ with a logarithmic sigmoid map, so every iterate is
feasible and a factor of stiffness counts the same wherever it is:

$$p_j(z) = \exp\!\big(\ln l_j + (\ln u_j - \ln l_j)\,\sigma(z_j)\big),\qquad
  \sigma(z) = 1/(1 + e^{-z}).$$

The objective is a smooth worst case over an overload envelope $a_1..a_n$ of a summary
metric $f$ normalised by its baseline worst case $f_0 = \max_k f(p_0, a_k)$, plus a linear
stiffness/mass penalty (bigger bearings and heavier parts cost weight):

$$J(z) = \tau\,\ln\sum_{k=1}^n \exp\!\Big(\frac{f(p(z), a_k)}{\tau f_0}\Big)
        + w\,\frac{1}{P}\sum_{j=1}^P \frac{p_j}{p_{0,j}}.$$

The log-sum-exp satisfies $\max_k f_k/f_0 \le J_{lse} \le \max_k f_k/f_0 + \tau\ln n$, so it
is a smooth, differentiable upper bound of the normalised worst case that tends to it as
$\tau\to 0$. `optimize` minimises $J$ with optax L-BFGS and a zoom line search (strong Wolfe
conditions), which makes the smoothed objective decrease monotonically; an iterate that
would not decrease $J$ is rejected and ends the run.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from .gearbox import Gearbox
from .maneuver import LevelFlight
from .metrics import SUMMARY_NAMES, summarize
from .sensitivity import gradient_settings, resolve_parameters, set_parameters
from .solve import simulate
from .units import G0

__all__ = ["BoundedDesign", "EnvelopeObjective", "OptimizationResult", "optimize", "smooth_max"]


def smooth_max(x: Float[Array, " n"], temperature: float | Float[Array, ""]) -> Float[Array, ""]:
    r"""Log-sum-exp smooth maximum $\tau\ln\sum_k e^{x_k/\tau}$, in $[\max x, \max x + \tau\ln n]$.

    **Arguments:**

    - `x`: values, shape `(n,)`.
    - `temperature`: $\tau > 0$, same units as `x`.

    **Returns:** the smooth maximum, scalar.
    """
    return temperature * jax.nn.logsumexp(x / temperature)


class BoundedDesign(eqx.Module):
    r"""Named design parameters in log-scaled box bounds, $p(z)$ of the module docstring.

    **Arguments:**

    - `names`: parameter names of :mod:`jaxgear.sensitivity`, e.g.
      `("bearing1.k_radial", "bearing2.k_radial")`.
    - `lower`, `upper`: bounds in SI units, shape `(P,)`, `0 < lower < upper`.
    """

    names: tuple[str, ...] = eqx.field(static=True)
    lower: Float[Array, " P"]
    upper: Float[Array, " P"]

    def __init__(self, names: Sequence[str], lower: Float[ArrayLike, " P"] | Sequence[float],
                 upper: Float[ArrayLike, " P"] | Sequence[float]):
        self.names = (names,) if isinstance(names, str) else tuple(names)
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
        if lo.shape != (len(self.names),) or hi.shape != (len(self.names),):
            raise ValueError(
                f"BoundedDesign: lower (shape {lo.shape}) and upper (shape {hi.shape}) need one "
                f"bound per name ({len(self.names)} names)"
            )
        for j, n in enumerate(self.names):
            if not (np.isfinite(lo[j]) and np.isfinite(hi[j]) and 0.0 < lo[j] < hi[j]):
                raise ValueError(f"BoundedDesign: {n!r}: bounds lower={lo[j]!r}, upper={hi[j]!r} "
                                 "must be finite with 0 < lower < upper")
        self.lower = jnp.asarray(lo)
        self.upper = jnp.asarray(hi)

    def to_params(self, z: Float[Array, " P"]) -> dict[str, Float[Array, ""]]:
        """Parameter values `{name: p_j(z_j)}` (SI) of the unconstrained variables `z`."""
        lo, hi = jnp.log(self.lower), jnp.log(self.upper)
        p = jnp.exp(lo + (hi - lo) * jax.nn.sigmoid(z))
        return {n: p[j] for j, n in enumerate(self.names)}

    def from_params(self, values: dict) -> Float[Array, " P"]:
        """Unconstrained `z` of parameter values strictly inside the bounds (inverse map)."""
        p = jnp.stack([jnp.asarray(values[n], dtype=float) for n in self.names])
        lo, hi = jnp.log(self.lower), jnp.log(self.upper)
        s = (jnp.log(p) - lo) / (hi - lo)
        s = eqx.error_if(s, (s <= 0.0) | (s >= 1.0),
                         "BoundedDesign.from_params: a value lies on or outside its bounds")
        return jnp.log(s) - jnp.log1p(-s)


class EnvelopeObjective(eqx.Module):
    r"""Smooth worst case of a metric over a level-flight overload envelope plus a penalty.

    $J(z)$ of the module docstring. Evaluate with `obj(z)` (a scalar) or `obj.metrics(z)`
    (the metric at every overload, SI).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox` (the baseline design).
    - `design`: a :class:`BoundedDesign`.
    - `accel_g`: the envelope, overloads along body x in g, shape `(n,)`.
    - `metric`: a summary metric name (e.g. `"dte_std"`, `"bearing1_radial_mean"`).
    - `temperature`: $\tau$ of the log-sum-exp, relative to the baseline worst case, > 0.
    - `penalty`: weight $w \ge 0$ of the mean relative parameter size.
    - `settings`: `simulate` keyword settings (`duration`, `transient`, `sample_rate`,
      `adjoint`, `max_steps`); reverse-mode checkpoints are sized from a baseline probe when
      no `adjoint` is given (see :func:`jaxgear.sensitivity.gradient_settings`).
    """

    model: eqx.Module
    design: BoundedDesign
    accel_g: Float[Array, " n"]
    metric: str = eqx.field(static=True)
    temperature: float = eqx.field(static=True)
    penalty: float = eqx.field(static=True)
    reference: Float[Array, ""]
    baseline: Float[Array, " P"]
    settings: tuple = eqx.field(static=True)

    def __init__(self, model: Gearbox, design: BoundedDesign,
                 accel_g: Float[ArrayLike, " n"] | Sequence[float], *,
                 metric: str = "dte_std", temperature: float = 0.05, penalty: float = 0.0,
                 **settings):
        if metric not in SUMMARY_NAMES:
            raise ValueError(f"EnvelopeObjective: unknown metric {metric!r}; expected one of "
                             "jaxgear.SUMMARY_NAMES")
        if not (np.isfinite(temperature) and temperature > 0.0):
            raise ValueError(f"EnvelopeObjective: temperature={temperature!r} must be > 0")
        if not (np.isfinite(penalty) and penalty >= 0.0):
            raise ValueError(f"EnvelopeObjective: penalty={penalty!r} must be >= 0")
        accel_g = jnp.atleast_1d(jnp.asarray(accel_g, dtype=float))
        if accel_g.ndim != 1:
            raise ValueError(f"EnvelopeObjective: accel_g must be 1-D, got shape {accel_g.shape}")
        params = resolve_parameters(design.names, model, LevelFlight(0.0))
        if any(p.name == "overload" for p in params):
            raise ValueError("EnvelopeObjective: 'overload' is the envelope, not a design variable")
        p0 = jnp.stack([jnp.asarray(p.get(model, LevelFlight(0.0)), dtype=float) for p in params])
        fwd = {k: v for k, v in settings.items() if k != "adjoint"}
        f0, steps = _baseline(model, accel_g, metric, fwd)
        if "adjoint" not in settings:
            settings = {**settings, **gradient_settings(int(jnp.max(steps)))}
        self.model = model
        self.design = design
        self.accel_g = accel_g
        self.metric = metric
        self.temperature = float(temperature)
        self.penalty = float(penalty)
        self.reference = jnp.max(f0)
        self.baseline = p0
        self.settings = tuple(sorted(settings.items()))

    def metrics(self, z: Float[Array, " P"]) -> Float[Array, " n"]:
        """The metric at each overload of the envelope for design `z`, SI, shape `(n,)`."""
        values = self.design.to_params(z)

        def one(a):
            mo, ma = set_parameters(self.model, LevelFlight(a * G0), values)
            return summarize(simulate(mo, ma, **dict(self.settings)))[self.metric]

        return jax.vmap(one)(self.accel_g)

    def value(self, z: Float[Array, " P"], f: Float[Array, " n"]) -> Float[Array, ""]:
        """$J$ from the metrics `f` at design `z` (see `__call__`)."""
        p = jnp.stack([v for v in self.design.to_params(z).values()])
        return (smooth_max(f / self.reference, self.temperature)
                + self.penalty * jnp.mean(p / self.baseline))

    def __call__(self, z: Float[Array, " P"]) -> Float[Array, ""]:
        return self.value(z, self.metrics(z))


@eqx.filter_jit
def _baseline(model, accel_g, metric, settings):
    def one(a):
        res = simulate(model, LevelFlight(a * G0), **settings)
        return summarize(res)[metric], res.num_steps

    return jax.vmap(one)(accel_g)


class OptimizationResult(eqx.Module):
    """History and optimum of :func:`optimize`.

    **Fields:**

    - `z`: the optimum's unconstrained variables, shape `(P,)`; `params`: `{name: value}` SI.
    - `history`: objective $J$ at each accepted iterate (the start first), shape `(k+1,)`.
    - `grad_norm`: $\\|∇_z J\\|$ at each accepted iterate, shape `(k+1,)` (NaN at the start,
      whose gradient the first line search computes internally).
    - `params_history`: parameter values at each accepted iterate, SI, shape `(k+1, P)`.
    - `stopped`: why the run ended (`"max_steps"`, `"tolerance"` or `"no decrease"`).
    """

    z: Float[Array, " P"]
    params: dict
    history: Float[Array, " k"]
    grad_norm: Float[Array, " k"]
    params_history: Float[Array, "k P"]
    stopped: str = eqx.field(static=True)


@eqx.filter_jit
def _step(objective, opt, z, state):
    value, grad = optax.value_and_grad_from_state(objective)(z, state=state)
    updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=objective)
    z = optax.apply_updates(z, updates)
    return z, state


@eqx.filter_jit
def _value_and_grad(objective, z):
    return jax.value_and_grad(objective)(z)


@eqx.filter_jit
def _value(objective, z):
    return objective(z)


def optimize(
    objective: EnvelopeObjective,
    z0: Float[ArrayLike, " P"] | None = None,
    *,
    steps: int = 10,
    optimizer: optax.GradientTransformationExtraArgs | None = None,
    gtol: float = 1e-6,
) -> OptimizationResult:
    r"""Minimise a smooth design objective with optax (default: L-BFGS + zoom line search).

    **Arguments:**

    - `objective`: e.g. an :class:`EnvelopeObjective` (any equinox Module `z -> J`).
    - `z0`: starting unconstrained variables, shape `(P,)`; default: the baseline design
      (`objective.design.from_params` of the model's current values).
    - `steps`: maximum number of optimiser iterations.
    - `optimizer`: an optax transformation that takes `value`, `grad`, `value_fn` extra
      arguments (default `optax.lbfgs(memory_size=5, linesearch=zoom(max 12 steps))`).
    - `gtol`: stop when $\|∇_z J\| <$ `gtol`.

    **Returns:** an :class:`OptimizationResult`; `history` is non-increasing.
    """
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"optimize: steps={steps!r} must be an integer >= 1")
    design = objective.design
    if z0 is None:
        vals = dict(zip(design.names, objective.baseline))
        z0 = design.from_params(vals)
    z = jnp.asarray(z0, dtype=float)
    if optimizer is None:
        optimizer = optax.lbfgs(
            memory_size=5,
            linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=12, initial_guess_strategy="one"),
        )
    state = optimizer.init(z)
    # forward-only start value (the first step's line search computes the gradient itself)
    hist, gn, ph = [float(_value(objective, z))], [float("nan")], [_pvec(design, z)]
    stopped = "max_steps"
    for _ in range(steps):
        if gn[-1] < gtol:
            stopped = "tolerance"
            break
        z_new, state_new = _step(objective, optimizer, z, state)
        # the line search has already evaluated J and ∇J at the new iterate
        J_new = optax.tree_utils.tree_get(state_new, "value")
        g_new = optax.tree_utils.tree_get(state_new, "grad")
        if J_new is None or g_new is None:
            J_new, g_new = _value_and_grad(objective, z_new)
        if not (float(J_new) < hist[-1]):
            stopped = "no decrease"
            break
        z, state = z_new, state_new
        hist.append(float(J_new))
        gn.append(float(jnp.linalg.norm(g_new)))
        ph.append(_pvec(design, z))
    return OptimizationResult(
        z=z,
        params=design.to_params(z),
        history=jnp.asarray(hist),
        grad_norm=jnp.asarray(gn),
        params_history=jnp.asarray(np.stack(ph)),
        stopped=stopped,
    )


def _pvec(design: BoundedDesign, z) -> np.ndarray:
    return np.asarray(jnp.stack(list(design.to_params(z).values())))
