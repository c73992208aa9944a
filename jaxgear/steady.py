r"""Periodic steady state by shooting, speed sweeps with continuation (docs/steady-state.md).

**Method: shooting.** For a time-invariant maneuver the excitation of the gearbox (mesh
stiffness, transmission error, runouts, a :class:`jaxgear.PeriodicLoad`) is periodic with a
period $T$ (:func:`excitation_periods`): the mesh period $T_m = 1/f_m$ without runouts, or the
shortest common period of the meshes (a gear train's), the shafts and the external load, exact
from the integer tooth counts. The steady state is the
fixed point of the one-period map $P$ of the reduced equations of `jaxgear.solve`
($y = [η, \dot η]$ scaled as there, excitation fully on):

$$r(y_0) = P(y_0) - y_0 = 0,$$

solved by Newton / chord iterations with an LU solve of $\partial P/\partial y_0 - I$. The
period map is 64 fixed Tsit5 steps per mesh period (a `lax.scan`; doubled at low speed for
the explicit method's stability), the monodromy matrix $\partial P/\partial y_0$ is formed
from the variational equation integrated with the period in the modal coordinates of the
linear part (:func:`_modal_tangent`; `monodromy="jacfwd"`: forward-mode differentiation
through the period, all columns at once; the same matrix to round-off) and kept, with Broyden's
rank-one update after each step, while the residual contracts (`method="chord"`, the
default). The solution is differentiated by the implicit
function theorem (`optimistix.internal.implicit_jvp`, the rule of
`optimistix.ImplicitAdjoint`), in forward and reverse mode: gradients of steady-state metrics
do not depend on the iterations. Shooting was chosen over harmonic balance by measurement
(docs/steady-state.md#why-shooting): once the teeth separate a harmonic balance needs 16–32
harmonics per mode for 1e-5…1e-7 (measured on the single-DOF pair), i.e. a dense Newton
matrix of modes × (2H + 1) unknowns, while shooting's unknowns are the 2m states.

**Stability.** The Floquet multipliers are the eigenvalues of the monodromy matrix
$\partial P/\partial y_0$ (the last one formed, or a carried-over one, checked and updated
on its dominant subspace by a Rayleigh–Ritz step at the solution, or formed anew there:
:func:`periodic_orbit`); the orbit is stable when all have modulus < 1.

**Speed sweeps** (:func:`speed_sweep`) update the speed with `eqx.tree_at(lambda m: m.speed,
...)` (the mesh frequency, the input torque, the gyroscopic terms and the shaft orders follow
it, nothing is rebuilt; only the fixed step count's doubling at low speed recompiles) and
start each Newton solve from a secant predictor through the two previous solutions
(continuation), with the previous speeds' monodromy matrix extrapolated the same way,
formed anew only where it does not contract (`reuse_monodromy=False`: one formed at every
predictor). When Newton fails, or lands on an unstable orbit
(past a fold of the branch), the state is integrated over `settle_periods` periods from the
previous solution and Newton is restarted from there: the sweep follows the physical jump,
so sweeping up and down shows the hysteresis of a softening (contact-loss) resonance.

Derivatives: forward mode (`jax.jvp`, `jax.jacfwd`) and, with fixed steps (the default),
reverse mode (`jax.grad`) through :func:`steady_state` and :func:`periodic_orbit`; with
adaptive steps (`steps_per_mesh_period=None`) forward mode only. The reduced equations are
those of `jaxgear.solve` (its `reduce_system`, one implementation) with the start-up ramp off;
derivatives with respect to the speed include the motion of the step times with the period
(:func:`_mesh_time_term`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any, Literal

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .bearing import bearing_load_components
from .gear.runtime import RuntimeMesh
from .gear.runtime import evaluate_mesh as _runtime_mesh_force
from .gearbox import Gearbox, model_bearings
from .maneuver import AbstractManeuver, LevelFlight, PeriodicLoad, RotatingBase
from .results import RESULTS
from .solve import (
    Response,
    UnrolledTsit5,
    reduce_system,
    reduced_accel,
    reduced_vector_field,
    startup_ramp,
)
from .solve import inverse as _inverse
from .units import RPM

try:  # the implicit-function-theorem rule of optimistix.ImplicitAdjoint
    from optimistix.internal import implicit_jvp
except ImportError:  # pragma: no cover - older optimistix
    from optimistix._ad import implicit_jvp

__all__ = [
    "BacklashOscillator",
    "PeriodicOrbit",
    "SpeedSweep",
    "SteadyState",
    "excitation_periods",
    "periodic_orbit",
    "speed_orders",
    "speed_sweep",
    "steady_metrics",
    "steady_state",
    "without_runouts",
]

_Q_SCALE = 1e-6  # the state scaling of jaxgear.solve (η / 1e-6)


# ------------------------------------------------------------------- generic shooting


class PeriodicOrbit(eqx.Module):
    """A periodic solution of `dy/dt = f(t, y, args)` found by shooting.

    **Fields:**

    - `y0`: the state at `t0` on the orbit (not converged: the last iterate evaluated, the
      one whose `residual` and `recorded` states these are).
    - `multipliers`: Floquet multipliers (eigenvalues of the monodromy matrix), complex,
      sorted by decreasing modulus.
    - `stable`: all multipliers inside the unit circle (bool array).
    - `converged`: Newton converged and the state is finite (bool array).
    - `residual`: max-norm of `P(y0) − y0` (state units).
    - `newton_steps`: Newton (or chord) iterations used.
    - `jacobians`: monodromy matrices formed (each one a period integration with `d`
      tangent columns; the dominant cost).
    - `monodromy`: the monodromy matrix whose eigenvalues are `multipliers` (the last one
      formed, or the given one updated on its dominant subspace: :func:`periodic_orbit`);
      a `monodromy_guess` for a nearby solve.
    - `periods`: period integrations run (one per iteration, with or without tangent
      columns, and a Rayleigh–Ritz check's own).
    - `recorded`: with `record_every`, the state at steps 0, `record_every`, ... of the last
      period integration, the one from `y0` (no derivatives; None otherwise).
    """

    y0: Array
    multipliers: Array
    stable: Array
    converged: Array
    residual: Array
    newton_steps: Array
    jacobians: Array | None = None
    monodromy: Array | None = None
    recorded: Array | None = None
    periods: Array | None = None


class _Shooting(eqx.Module):
    """Static settings of one shooting solve (periodic_orbit)."""

    rtol: float
    atol: float
    ode_rtol: float
    ode_atol: float
    max_steps: int
    newton_steps: int
    fixed_steps: int | None
    method: str
    contraction: float
    floquet_tol: float
    t0: float
    # with fixed steps: y at every `record_every`-th step of each period integration is kept
    # (the last one's is PeriodicOrbit.recorded); None: nothing kept
    record_every: int | None = None
    # (setup, apply) of a structured monodromy product (fixed steps only): setup(args) → aux,
    # apply(aux, y, W, args, t0, period, n) → (P(y), ∂P/∂y W); None: forward-mode AD
    tangent_map: Any = eqx.field(static=True, default=None)


def _fixed_steps(vector_field, y0, args, t0, period, n, every=None, record=None):
    """`n` equal steps of the 5th-order Tsitouras method (the :class:`UnrolledTsit5` step)
    over one period: a `lax.scan`, so differentiable in forward and reverse mode. Returns
    the end state, or with `every` the states at steps 0, every, 2·every, ... (n/every;
    of a tuple state, its first part). With `record` (an integer) the end state and `y`
    (the first part of a tuple state) at steps 0, record, 2·record, ... (n/record, d)."""
    term = dfx.ODETerm(vector_field)
    solver = UnrolledTsit5()
    h = period / n
    keep = every is not None or record is not None

    def body(carry, k):
        y, f = carry
        t = t0 + k * h
        y1, _, _, f1, _ = solver.step(term, t, t + h, y, args, f, False)
        return (y1, f1), ((y[0] if isinstance(y, tuple) else y) if keep else None)

    (y, _), ys = jax.lax.scan(body, (y0, vector_field(t0, y0, args)), jnp.arange(float(n)))
    if record is not None:
        return y, ys[::record]
    return y if every is None else ys[::every]


def _period_map(vector_field, y0, args, period, dtmax, cfg: _Shooting):
    """One period from `cfg.t0`: fixed steps (`cfg.fixed_steps`) or adaptive (diffrax,
    forward mode only). Returns the end state, whether the integration succeeded, and the
    states kept (`cfg.record_every`; None when not kept)."""
    if cfg.fixed_steps is not None:
        if cfg.record_every is not None:
            y, ys = _fixed_steps(vector_field, y0, args, cfg.t0, period, cfg.fixed_steps,
                                 record=cfg.record_every)
            return y, jnp.all(jnp.isfinite(y)), ys
        y = _fixed_steps(vector_field, y0, args, cfg.t0, period, cfg.fixed_steps)
        return y, jnp.all(jnp.isfinite(y)), None
    controller = dfx.PIDController(rtol=cfg.ode_rtol, atol=cfg.ode_atol, pcoeff=0.3, icoeff=0.4,
                                   dtmax=dtmax)
    sol = dfx.diffeqsolve(dfx.ODETerm(vector_field), UnrolledTsit5(), cfg.t0, cfg.t0 + period,
                          period / 64.0, y0, args=args, saveat=dfx.SaveAt(t1=True),
                          stepsize_controller=controller, adjoint=dfx.ForwardMode(),
                          max_steps=cfg.max_steps, throw=False)
    return sol.ys[-1], sol.result == dfx.RESULTS.successful, None


def _value_and_monodromy(vector_field, y, args, period, dtmax, cfg):
    """P(y), the monodromy matrix ∂P/∂y (forward mode, all columns at once: `jax.jacfwd`),
    the integration's success and the states kept (:func:`_period_map`)."""
    def f(z):
        out = _period_map(vector_field, z, args, period, dtmax, cfg)
        return out[0], out

    J, (py, ok, ys) = jax.jacfwd(f, has_aux=True)(y)
    return py, J, ok, ys


def _ritz_basis(J, k):
    """The subspace of the Rayleigh–Ritz check (:func:`_ritz`): an orthonormal basis of the
    real and imaginary parts of the eigenvectors of the `k + 1` largest multipliers of `J`
    (one of each conjugate pair: 2k + 2 columns)."""
    mu, V = jnp.linalg.eig(J)
    amu = jnp.abs(mu)
    key = jnp.where(mu.imag >= 0.0, -amu, jnp.inf)  # one of each conjugate pair
    top = jnp.argsort(key)[:k + 1]
    W = jnp.concatenate([V[:, top].real, V[:, top].imag], axis=1)
    Q, _ = jnp.linalg.qr(W)
    return Q


def _ritz_check(Q, JQ, J, tol, k):
    """The test of :func:`_ritz` from the basis `Q` and `JQ` = J(y) Q."""
    lam, Z = jnp.linalg.eig(Q.T @ JQ)
    X = Q.astype(Z.dtype) @ Z
    res = jnp.linalg.norm(JQ.astype(Z.dtype) @ Z - X * lam[None, :], axis=0) / jnp.maximum(
        jnp.linalg.norm(X, axis=0), 1e-300)
    rank = jnp.argsort(jnp.argsort(-jnp.abs(lam)))
    ok = jnp.all(jnp.where(rank < 2 * k, res <= tol, True))
    return ok, J + (JQ - J @ Q) @ Q.T


def _ritz(jmul, y, J, tol, k):
    """Rayleigh–Ritz check of the dominant Floquet multipliers of `J` at the solution `y`.

    Q (:func:`_ritz_basis`): an orthonormal basis of the real and imaginary parts of the
    eigenvectors of the `k + 1` largest multipliers of J (one of each conjugate pair: 2k + 2
    columns); `J(y) Q` = `jmul(y, Q)` (the exact monodromy matrix on that subspace: one jvp
    per column, or the structured product). Returns whether the
    2k largest Ritz pairs (λ, x = Q z) of `Qᵀ J(y) Q` (the last pair of the subspace is the
    least accurate: it is not checked) have the residual ‖J(y)x − λx‖ ≤ `tol`, and J
    updated to act as J(y) on span Q (`J + (J(y)Q − JQ)Qᵀ`): its eigenvalues are the
    multipliers reported."""
    Q = _ritz_basis(J, k)
    return _ritz_check(Q, jmul(y, Q), J, tol, k)


def _shoot(inputs):
    """The primal shooting solve (implicit_jvp's `fn_primal`): Newton / chord iterations on
    r(y) = P(y) − y, the monodromy matrix reused while the residual contracts.

    One loop whose every pass evaluates P at the current iterate — with the monodromy
    matrix when one is due (the start unless a matrix is given, `"newton"`, slow
    contraction, or a final one for the Floquet multipliers), so that the program holds a
    single copy of the Jacobian integration (compile time). With a structured monodromy
    product (`cfg.tangent_map`), a pass whose iterate is predicted to converge (the chord's
    contraction so far applied to its residual) also carries the columns of the
    Rayleigh–Ritz check (:func:`_ritz`) through its period integration: when it converges,
    the check needs no integration of its own; when it does not, those columns are lost
    (a few tangent columns on one period)."""
    vector_field, y_guess, args, period, dtmax, cfg, J0, have_J0 = inputs
    d = y_guess.shape[0]
    eye = jnp.eye(d)
    k_ritz = min(6, max(d // 2 - 1, 1))
    n_q = min(2 * k_ritz + 2, d)  # the columns of _ritz_basis

    def pmap(z):
        return _period_map(vector_field, z, args, period, dtmax, cfg)

    tm = cfg.tangent_map if cfg.fixed_steps is not None else None
    aux = tm[0](args) if tm is not None else None
    rec = cfg.record_every if cfg.fixed_steps is not None else None

    def apply_tm(y, W):  # (P(y), ∂P/∂y W, the states kept)
        if rec is None:
            p, JW = tm[1](aux, y, W, args, cfg.t0, period, cfg.fixed_steps)
            return p, JW, None
        return tm[1](aux, y, W, args, cfg.t0, period, cfg.fixed_steps, every=rec)

    def value_and_monodromy(y):
        if tm is None:
            return _value_and_monodromy(vector_field, y, args, period, dtmax, cfg)
        p, J, ys = apply_tm(y, eye)
        return p, J, jnp.all(jnp.isfinite(p)), ys

    def jmul(y, W):
        if tm is None:
            return jax.vmap(lambda w: jax.jvp(lambda z: pmap(z)[0], (y,), (w,))[1], in_axes=1,
                            out_axes=1)(W)
        return apply_tm(y, W)[1]

    no_q = (jnp.zeros((d, n_q)), jnp.zeros((d, n_q)), jnp.asarray(False))

    def evaluate(y, J, yJ, nj, mode, Jb):
        # mode 0: P(y); 1: P(y) and the monodromy matrix; 2: P(y) and J(y)Q on the basis Q of
        # the Rayleigh–Ritz check of Jb (structured product only)
        def plain(_):
            p, ok, ys = pmap(y)
            return (p, J, yJ, nj, ok, ys) + no_q

        def with_j(_):
            p, Jn, ok, ys = value_and_monodromy(y)
            return (p, Jn, y, nj + 1, ok, ys) + no_q

        def with_q(_):
            Q = _ritz_basis(Jb, k_ritz)
            p, JQ, ys = apply_tm(y, Q)
            return p, J, yJ, nj, jnp.all(jnp.isfinite(p)), ys, Q, JQ, jnp.asarray(True)

        branches = (plain, with_j) if tm is None else (plain, with_j, with_q)
        return jax.lax.switch(mode, branches, None)

    def floquet(y, J, Jb, yJ, scale, Q, JQ, have_q):
        # the last J serves as it is if formed within the Newton tolerance of the solution;
        # otherwise (formed at an earlier iterate, or given: the previous speed of a sweep)
        # if its dominant multipliers pass the Rayleigh–Ritz check at y (then J is updated
        # on their subspace; J(y)Q from this pass's integration when it carried Q)
        # (on the matrix as formed or given, Jb: Broyden's updates serve the iterations only)
        near = jnp.max(jnp.abs(y - yJ)) <= scale

        def ritz(_):  # (+ the period integrations it ran)
            return jax.lax.cond(
                have_q, lambda _: _ritz_check(Q, JQ, Jb, cfg.floquet_tol, k_ritz) + (0,),
                lambda _: _ritz(jmul, y, Jb, cfg.floquet_tol, k_ritz) + (1,), None)

        return jax.lax.cond(near, lambda _: (jnp.asarray(True), J, 0), ritz, None)

    inf = jnp.asarray(jnp.inf)
    have_J0 = jnp.asarray(have_J0)
    ys0 = None if rec is None else jnp.zeros((cfg.fixed_steps // rec, d))
    # state: pass, y, the step that led to y, the residual before, J, where J was formed,
    # Jacobians formed, integration ok, converged, the next pass's mode (evaluate), phase (0
    # Newton, 1 final J, 2 done, 3 iteration limit: at most `newton_steps` steps), residual,
    # the last step, the matrix as formed, the states kept by the last pass, the period
    # integrations run, the iterate the last pass evaluated
    init = (jnp.asarray(0), y_guess, inf, inf, jnp.asarray(J0, dtype=float),
            jnp.where(have_J0, inf, y_guess), jnp.asarray(0), jnp.asarray(True),
            jnp.asarray(False), jnp.where(have_J0, 0, 1).astype(jnp.int32), jnp.asarray(0), inf,
            jnp.zeros(d),
            jnp.asarray(J0, dtype=float), ys0, jnp.asarray(0), y_guess)

    def cond(c):
        y, ok, phase = c[1], c[7], c[10]
        return (phase < 2) & ok & jnp.all(jnp.isfinite(y))

    def body(c):
        k, y, dy_max, r_prev, J, yJ, nj, _, conv, mode, phase, _, dy_prev, Jb, _, n_int, _ = c
        J_kept = J
        p, J, yJ, nj, ok, ys, Q, JQ, have_q = evaluate(y, J, yJ, nj, mode, Jb)
        need_j = mode == 1
        Jb = jnp.where(need_j, J, Jb)  # the matrix as formed (or given)
        r = p - y
        r_max = jnp.max(jnp.abs(r))
        if cfg.method == "chord":
            # Broyden's update of the kept matrix after a chord step dy with it: the new
            # residual is (J(y) − J) dy to first order, so J + r dyᵀ/|dy|² matches the secant
            # (the Floquet multipliers of an updated J go through the Rayleigh–Ritz check)
            n2 = dy_prev @ dy_prev
            upd = (~need_j) & (k > 0) & (n2 > 0.0) & (phase == 0)
            J = jnp.where(upd, J_kept + jnp.outer(r, dy_prev) / jnp.where(upd, n2, 1.0), J)
            yJ = jnp.where(upd, inf, yJ)
        scale = cfg.atol + cfg.rtol * jnp.max(jnp.abs(y))
        # the next step (J as it is: the Floquet check below changes J only once converged,
        # and then no step is taken)
        dy = -jnp.linalg.solve(J - eye, r)
        # converged: the residual is within the tolerance, and so is the step that led here
        # or the step that would follow (then y is kept: it is within the tolerance of the
        # root, and one period integration fewer is spent confirming it)
        conv = (phase == 1) | ((r_max <= scale)
                               & ((dy_max <= scale) | (jnp.max(jnp.abs(dy)) <= scale)))
        fl, J, extra = jax.lax.cond(conv & (phase == 0),
                                    lambda _: floquet(y, J, Jb, yJ, scale, Q, JQ, have_q),
                                    lambda _: (jnp.asarray(True), J, 0), None)
        phase = jnp.where(conv, jnp.where(fl | (phase == 1), 2, 1), 0)
        phase = jnp.where((phase == 0) & (k >= cfg.newton_steps), 3, phase)  # no steps left
        step = phase == 0
        y_next = jnp.where(step, y + dy, y)
        # slow contraction: the step that led here (taken with the matrix kept before this
        # pass) reduced the residual too little; a matrix formed in this pass has not been
        # tried yet, so it is not formed again at once
        slow = (r_max > cfg.contraction * r_prev) & ~need_j
        need_next = jnp.where(step, (cfg.method == "newton") | slow, phase == 1)
        # the Rayleigh–Ritz columns ride along when the next iterate is predicted to
        # converge (this step's contraction r/r_prev applied once more) and its check would
        # be needed (J not formed within the tolerance of it)
        pred = jnp.where(jnp.isfinite(r_prev) & (r_prev > 0.0),
                         r_max * (r_max / jnp.where(r_prev > 0.0, r_prev, 1.0)), inf)
        far = jnp.max(jnp.abs(y_next - yJ)) > scale
        with_q = (tm is not None) & step & (pred <= 0.5 * scale) & far
        mode = jnp.where(need_next, 1, jnp.where(with_q, 2, 0)).astype(jnp.int32)
        return (k + 1, y_next, jnp.where(step, jnp.max(jnp.abs(dy)), dy_max), r_max, J, yJ, nj,
                ok, conv, mode, phase, r_max, jnp.where(step, dy, 0.0), Jb, ys, n_int + 1 + extra,
                y)

    # the iterate the last pass evaluated: the solution when converged (no step follows it);
    # otherwise the last iterate whose residual (`rnorm`) and kept states are known, not the
    # step beyond it that was never integrated
    k, _, _, _, J, _, nj, ok, conv, _, phase, rnorm, _, _, ys, n_int, y = jax.lax.while_loop(
        cond, body, init)
    conv = conv & (phase == 2) & ok & jnp.all(jnp.isfinite(y)) & jnp.all(jnp.isfinite(J))
    return y, jax.lax.stop_gradient((J, conv, rnorm, k, nj, ys, n_int))


def _shoot_rewrite(root, aux, inputs):
    """The residual whose root the solve is (implicit_jvp's `fn_rewrite`)."""
    vector_field, _, args, period, dtmax, cfg = inputs[:6]
    return _period_map(vector_field, root, args, period, dtmax, cfg)[0] - root


def periodic_orbit(
    vector_field: Callable,
    y_guess: Float[ArrayLike, " d"],
    args: Any,
    *,
    period: Float[ArrayLike, ""],
    t0: float = 0.0,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    ode_rtol: float = 1e-9,
    ode_atol: float = 1e-9,
    dtmax: Float[ArrayLike, ""] | None = None,
    max_steps: int = 16384,
    newton_steps: int = 12,
    fixed_steps: int | None = None,
    method: Literal["newton", "chord"] = "newton",
    contraction: float = 0.05,
    floquet_tol: float = 1e-3,
    monodromy_guess: Float[ArrayLike, "d d"] | None = None,
    use_guess: ArrayLike = True,
    tangent_map: tuple[Callable, Callable] | None = None,
    record_every: int | None = None,
) -> PeriodicOrbit:
    r"""A periodic orbit of `dy/dt = vector_field(t, y, args)` of period `period` by shooting.

    Solves $r(y_0) = P(y_0) - y_0 = 0$, $P$ the integration from `t0` to `t0 + period` with
    the 5th-order Tsitouras method — `fixed_steps` equal steps (a `lax.scan`: forward- and
    reverse-mode differentiable), or adaptive steps to `ode_rtol`/`ode_atol` (forward mode
    only) — by Newton's method from `y_guess`. The monodromy matrix $J = \partial P/\partial
    y_0$ is formed by forward-mode differentiation through the period (all columns at once;
    or by `tangent_map`, below);
    `method="newton"` forms it at every iteration, `"chord"` keeps it, with Broyden's
    rank-one update $J \leftarrow J + r\,\delta y^T/|\delta y|^2$ after each step, while the
    residual falls by at least the factor `contraction` per iteration (a nearly linear
    system needs one). Converged when the residual is below `atol + rtol·max|y|`
    and so is the step that led to the iterate or the step that would follow it.

    The Floquet multipliers are the eigenvalues of the last $J$ formed when it was formed
    within the Newton tolerance of the solution. Otherwise (formed at an earlier iterate, or
    given as `monodromy_guess`) a Rayleigh–Ritz check at the solution: on the subspace $Q$
    of the real and imaginary parts of the eigenvectors of its seven largest multipliers
    (one of each conjugate pair, fourteen columns; fewer for a small system) $J(y^*)Q$ is
    formed by one `jvp` per column (or the `tangent_map`); if the twelve largest Ritz pairs
    of $Q^TJ(y^*)Q$ have the residual $\|J(y^*)x - λx\| \le$ `floquet_tol`, $J$ is updated to
    act as $J(y^*)$ on $Q$ and its eigenvalues are reported; otherwise $J$ is formed anew
    at the solution.

    `monodromy_guess` (e.g. the `monodromy` of a solve at a nearby speed; used when
    `use_guess` is true) replaces the first monodromy matrix: the chord iterations start
    with it, and a new one is formed only when the residual stops contracting or the
    Rayleigh–Ritz check fails.

    Differentiable in `args` (`y_guess` has no influence) by the implicit function theorem
    (`optimistix.internal.implicit_jvp`, as `optimistix.ImplicitAdjoint`): the tangent
    solves $(J - I)\,\dot y = -\partial_{args} P\,\dot{args}$; reverse mode needs
    `fixed_steps`.

    **Arguments:**

    - `vector_field`: `f(t, y, args)`, a pure JAX function (a global function).
    - `y_guess`: starting state, shape `(d,)`.
    - `args`: the pytree passed to `vector_field` (differentiable).
    - `period`: T, in the units of t; `t0`: the start time (phase) of the orbit.
    - `rtol`, `atol`: Newton tolerances; `ode_rtol`, `ode_atol`, `dtmax`, `max_steps`:
      settings of an adaptive period integration; `fixed_steps`: equal steps per period.
    - `newton_steps`: iteration limit; `method`, `contraction`, `floquet_tol`,
      `monodromy_guess`, `use_guess` (a traced bool is fine): above.
    - `tangent_map`: with `fixed_steps`, a structured product with the monodromy matrix
      instead of forward-mode differentiation through the period: a pair `(setup, apply)`,
      `setup(args)` → `aux` (once per solve), `apply(aux, y, W, args, t0, period, n)` →
      `(P(y), ∂P/∂y · W)` for a `(d, c)` block `W` (the gearbox's is the variational equation
      in modal coordinates, docs/steady-state.md#method-shooting); default: `jax.jacfwd`.
      With a `tangent_map`, an iteration predicted to converge (the contraction so far
      applied to its residual) integrates the Rayleigh–Ritz columns with its period, so the
      check costs no integration of its own when it does converge.
    - `record_every`: with `fixed_steps` (a divisor of it), keep the state at every
      `record_every`-th step of each period integration; the last one's (the integration
      from the solution) is returned as `recorded` (the orbit's samples without a further
      integration). A `tangent_map`'s `apply` is then called with the keyword
      `every=record_every` and returns those states as a third output.

    **Returns:** :class:`PeriodicOrbit` (never raises: see `converged`).
    """
    if method not in ("newton", "chord"):
        raise ValueError(f"periodic_orbit: method={method!r}; expected 'newton' or 'chord'")
    if fixed_steps is not None and not (isinstance(fixed_steps, int) and fixed_steps >= 1):
        raise ValueError(f"periodic_orbit: fixed_steps={fixed_steps!r} must be an integer >= 1")
    if record_every is not None and not (
            fixed_steps is not None and isinstance(record_every, int) and record_every >= 1
            and fixed_steps % record_every == 0):
        raise ValueError(f"periodic_orbit: record_every={record_every!r} must be a divisor of "
                         f"fixed_steps={fixed_steps!r}")
    y_guess = jnp.asarray(y_guess, dtype=float)
    period = jnp.asarray(period, dtype=float)
    dtmax_ = period / 8.0 if dtmax is None else jnp.asarray(dtmax, dtype=float)
    cfg = _Shooting(rtol=float(rtol), atol=float(atol), ode_rtol=float(ode_rtol),
                    ode_atol=float(ode_atol), max_steps=int(max_steps),
                    newton_steps=int(newton_steps), fixed_steps=fixed_steps, method=method,
                    contraction=float(contraction), floquet_tol=float(floquet_tol),
                    t0=float(t0), tangent_map=tangent_map, record_every=record_every)
    d = y_guess.shape[0]
    if monodromy_guess is None:
        J0, have = jnp.zeros((d, d)), jnp.asarray(False)
    else:
        J0 = jnp.asarray(monodromy_guess, dtype=float)
        if J0.shape != (d, d):
            raise ValueError(f"periodic_orbit: monodromy_guess has shape {J0.shape}; expected "
                             f"({d}, {d})")
        have = jnp.asarray(use_guess) & jnp.all(jnp.isfinite(J0))
    inputs = (vector_field, jax.lax.stop_gradient(y_guess), args, period, dtmax_, cfg,
              jax.lax.stop_gradient(J0), have)
    # (under the test suite's jaxtyping hook the functions are wrapped in closures;
    # implicit_jvp wants the global functions themselves)
    y, (J, conv, rnorm, k, nj, ys, n_int) = implicit_jvp(getattr(_shoot, "__wrapped__", _shoot),
                                              getattr(_shoot_rewrite, "__wrapped__",
                                                      _shoot_rewrite),
                                              inputs, frozenset(), lx.LU())
    mult = jnp.linalg.eigvals(J)
    mult = mult[jnp.argsort(-jnp.abs(mult))]
    return PeriodicOrbit(y0=y, multipliers=mult, stable=jnp.max(jnp.abs(mult)) < 1.0,
                         converged=conv, residual=rnorm, newton_steps=k, jacobians=nj,
                         monodromy=J, recorded=ys, periods=n_int)


def _integrate(vector_field, y0, args, t0, t1, ode, ts=None):
    """Plain adaptive integration (settling a state, or sampling an orbit at `ts`)."""
    rtol, atol, dtmax, max_steps = ode
    saveat = dfx.SaveAt(t1=True) if ts is None else dfx.SaveAt(ts=ts)
    sol = dfx.diffeqsolve(dfx.ODETerm(vector_field), UnrolledTsit5(), t0, t1, dtmax / 8.0, y0,
                          args=args, saveat=saveat,
                          stepsize_controller=dfx.PIDController(rtol=rtol, atol=atol, pcoeff=0.3,
                                                                icoeff=0.4, dtmax=dtmax),
                          adjoint=dfx.ForwardMode(), max_steps=max_steps, throw=False)
    return sol.ys, sol.result


# ---------------------------------------------------------- the single-DOF backlash pair


class BacklashOscillator(eqx.Module):
    r"""A single-DOF gear pair with backlash: one mesh, rigid supports, a harmonic force.

    The dimensionless equation of the relative displacement x along the line of action
    (docs/steady-state.md#the-single-dof-gear-pair)

    $$\ddot x + 2ζ\dot x + D_ε(x; b) = F_m + F_a \cos(Ω t),$$

    with the smoothed dead zone of the mesh element, $D_ε(x; b) =
    ε[\mathrm{softplus}((x - b)/ε) - \mathrm{softplus}((-x - b)/ε)]$ (docs/gear-mesh.md): unit
    stiffness in contact, a gap of half width `b` between the flanks. Time is in units of
    $1/ω_n$ and x in the length unit of `b`.

    **Fields:** `zeta`, `b`, `eps`, `f_mean` ($F_m$), `f_amp` ($F_a$), `omega` (Ω).
    """

    zeta: Float[Array, ""]
    b: Float[Array, ""]
    eps: Float[Array, ""]
    f_mean: Float[Array, ""]
    f_amp: Float[Array, ""]
    omega: Float[Array, ""]

    def __init__(self, zeta=0.05, b=1.0, eps=0.01, f_mean=0.1, f_amp=0.02, omega=1.0):
        for name, v in (("zeta", zeta), ("b", b), ("eps", eps), ("omega", omega)):
            if not isinstance(v, jax.core.Tracer) and not (np.isfinite(v) and float(v) > 0):
                raise ValueError(f"BacklashOscillator: {name}={v!r} must be finite and > 0")
        self.zeta, self.b, self.eps = (jnp.asarray(v, dtype=float) for v in (zeta, b, eps))
        self.f_mean, self.f_amp = jnp.asarray(f_mean, dtype=float), jnp.asarray(f_amp, dtype=float)
        self.omega = jnp.asarray(omega, dtype=float)

    def restoring(self, x):
        """The smoothed dead zone $D_ε(x; b)$."""
        e = self.eps
        return e * (jax.nn.softplus((x - self.b) / e) - jax.nn.softplus((-x - self.b) / e))

    def vector_field(self, t, y, args=None):
        """`d[x, ẋ]/dt` at time `t`."""
        x, v = y[0], y[1]
        f = self.f_mean + self.f_amp * jnp.cos(self.omega * t)
        return jnp.stack([v, f - 2.0 * self.zeta * v - self.restoring(x)])

    @property
    def period(self):
        return 2.0 * jnp.pi / self.omega


def _osc_field(t, y, osc):
    return osc.vector_field(t, y)


# --------------------------------------------------------------- the gearbox, reduced


# The reduced equations are those of `jaxgear.solve` (one implementation: `reduce_system`, its
# right-hand side `reduced_vector_field` and `reduced_accel`), with the start-up ramp off (t_ramp = 0: the
# excitation is fully on from t = 0). `args = (maneuver, reduced)`.


def _system(model: Gearbox, maneuver: AbstractManeuver):
    return reduce_system(model, maneuver, 0.0)


@eqx.filter_custom_jvp
def _mesh_time_term(t, y, args):
    r"""Zero, with the tangent the run-time mesh force leaves out: its explicit time
    derivative times the tangent of `t`.

    The run-time mesh force (`jaxgear.gear.runtime`) takes the time as a constant (its JVP
    rule has no `t` term), which is right for `simulate` (fixed output times). In the
    shooting the step times are `t_k = k T/n` with $T = N/f_m$: when the speed changes,
    the times move with the period and the mesh phase $f_m t_k = N k/n$ stays put. Without
    this term the derivative with respect to the speed would see the phase drift by
    $\dot f_m t_k$ (docs/steady-state.md#derivatives)."""
    return jnp.zeros_like(y)


@_mesh_time_term.def_jvp
def _mesh_time_term_jvp(primals, tangents):
    t, y, args = primals
    dt = tangents[0]
    zero = jnp.zeros_like(y)
    if dt is None:  # the usual case (monodromy, parameters other than the speed): free
        return zero, zero
    _, red = args
    m = red.Phi.shape[1]
    eta = y[:m] * _Q_SCALE
    etad = y[m:] * (_Q_SCALE * red.w_ref)
    ramp = jax.lax.stop_gradient(startup_ramp(t, red.t_ramp))

    def mesh_acc(tt):
        acc = jnp.zeros(m)
        for el, q0, P, B in zip(red.elements, red.el_q_s, red.el_Phi, red.el_B):
            fm = getattr(el, "force_model", None)
            if isinstance(fm, RuntimeMesh):
                acc = acc + B @ _runtime_mesh_force(fm, tt, q0 + P @ eta, P @ etad, ramp,
                                                    partials=False)
        return acc

    dacc = jax.jvp(mesh_acc, (t,), (dt,))[1]
    df = jnp.concatenate([jnp.zeros(m), dacc / (_Q_SCALE * red.w_ref)])
    return zero, jnp.where(red.valid, df, 0.0)


def _gearbox_field(t, y, args):
    """The reduced right-hand side of `jaxgear.solve` with the mesh force's time term in its
    derivatives (:func:`_mesh_time_term`; the values are those of `reduced_vector_field`)."""
    return reduced_vector_field(t, y, args) + _mesh_time_term(t, y, args)


# ------------------------------------------- the monodromy matrix in modal coordinates


class _ModalFrame(eqx.Module):
    """The linear part of the scaled reduced field in real modal form, and the channels of the
    nonlinear elements in those coordinates (built once per solve by :func:`_modal_frame`).

    `X` (d, d): y = X z, the real and imaginary parts of the eigenvectors of the constant
    linear part L (one column each per conjugate pair), `Xinv` its inverse; `diag`, `up`,
    `lo` (d,): the tridiagonal band of Xinv L X (2 × 2 blocks of the pairs); `R` (d, d): the
    rest, applied only when `dense` (the modal form failed its check, X = I: the plain form).
    Per element: `H`, `Hd` (k, d), the element's q and q̇ per unit z; `Bz` (d, k): z-rate per
    unit generalised force.
    """

    X: Array
    Xinv: Array
    diag: Array
    up: Array
    lo: Array
    R: Array
    dense: Array
    H: tuple
    Hd: tuple
    Bz: tuple


def _modal_frame(args) -> _ModalFrame:
    """:class:`_ModalFrame` of the reduced system `args = (maneuver, reduced)`.

    L = ∂f/∂y of the linear terms of the scaled field (y = [η/s, η̇/(s w)]):
    [[0, w I], [−A_K/w, −A_C]], A_lin = [A_K, A_C]. Its eigenvectors give the real modal
    basis; the basis is used when Xinv L X is tridiagonal to 1e-10 of |L| and X is well
    conditioned (‖X‖₁‖X⁻¹‖₁ ≤ 1e8), otherwise X = I (the dense linear part)."""
    red = jax.lax.stop_gradient(args[1])
    m = red.Phi.shape[1]
    d = 2 * m
    s, w = _Q_SCALE, red.w_ref
    A_K, A_C = red.A_lin[:, :m], red.A_lin[:, m:]
    L = jnp.concatenate([jnp.concatenate([jnp.zeros((m, m)), w * jnp.eye(m)], axis=1),
                         jnp.concatenate([-A_K / w, -A_C], axis=1)], axis=0)
    eye = jnp.eye(d)
    i, j = np.indices((d, d))
    band = jnp.asarray(np.abs(i - j) <= 1)
    if jax.default_backend() == "cpu":  # a general eigensolver (LAPACK geev)
        lam, V = jnp.linalg.eig(L)
        # a conjugate pair (adjacent in geev's order) gives the real and imaginary parts
        X = jnp.where(lam.imag[None, :] < 0.0, V.imag, V.real)
        Xinv = _inverse(X)  # (a level-2 form of jnp.linalg.inv: jaxgear.solve.inverse)
        Lz = Xinv @ L @ X
        scale = jnp.max(jnp.abs(L))
        cond = (jnp.max(jnp.sum(jnp.abs(X), axis=0))
                * jnp.max(jnp.sum(jnp.abs(Xinv), axis=0)))
        ok = (jnp.all(jnp.isfinite(Lz)) & jnp.all(jnp.isfinite(Xinv))
              & (jnp.max(jnp.abs(jnp.where(band, 0.0, Lz))) <= 1e-10 * scale)
              & (jnp.max(jnp.abs(X @ Xinv - eye)) <= 1e-10) & (cond <= 1e8))
        X, Xinv, Lz = (jnp.where(ok, a, b) for a, b in ((X, eye), (Xinv, eye), (Lz, L)))
    else:
        ok, X, Xinv, Lz = jnp.asarray(False), eye, eye, L
    R = jnp.where(ok, 0.0, jnp.where(band, 0.0, Lz))
    diag = jnp.diagonal(Lz)
    up = jnp.concatenate([jnp.diagonal(Lz, 1), jnp.zeros(1)])
    lo = jnp.concatenate([jnp.zeros(1), jnp.diagonal(Lz, -1)])
    Xe, Xd = s * X[:m], (s * w) * X[m:]
    Bout = Xinv[:, m:] / (s * w)
    return _ModalFrame(X=X, Xinv=Xinv, diag=diag, up=up, lo=lo, R=R, dense=~ok,
                       H=tuple(P @ Xe for P in red.el_Phi),
                       Hd=tuple(P @ Xd for P in red.el_Phi),
                       Bz=tuple(Bout @ B for B in red.el_B))


def _modal_tangent(t, y, Z, args, fr: _ModalFrame):
    r"""∂f/∂y (t, y) X Z in modal coordinates (Xinv of it): the tangent columns `Z` (d, c) of
    the scaled reduced field, without forming the dense linear part or the elements' full
    Jacobians; and the nonlinear elements' generalised forces at (t, y), evaluated on the
    way (the field's own: :func:`_modal_field`).

    The linear part is the band of Xinv L X. The run-time mesh force's derivative is
    $dg = -V(∂_qF_n\cdot dq + ∂_{\dot q}F_n\cdot d\dot q) - F_n V'(e_d\cdot dq)$
    (jaxgear.gear.runtime: the partials in closed form), rank two: its columns cost two
    row-vector products and two outer products. Other elements (nonlinear bearings) and the
    base loads of a rotating maneuver that is not folded into the linear part go through
    forward-mode differentiation, column by column (vmapped)."""
    maneuver, red = args
    m = red.Phi.shape[1]
    s, w = _Q_SCALE, red.w_ref
    eta = y[:m] * s
    etad = y[m:] * (s * w)
    dZ = fr.diag[:, None] * Z + fr.up[:, None] * jnp.roll(Z, -1, axis=0) \
        + fr.lo[:, None] * jnp.roll(Z, 1, axis=0)
    dZ = jax.lax.cond(fr.dense, lambda: dZ + fr.R @ Z, lambda: dZ)
    ramp = startup_ramp(t, red.t_ramp)
    forces = []
    for el, q0, P, H, Hd, Bz in zip(red.elements, red.el_q_s, red.el_Phi, fr.H, fr.Hd, fr.Bz):
        q, qd = q0 + P @ eta, P @ etad
        fm = getattr(el, "force_model", None)
        if isinstance(fm, RuntimeMesh):
            g, (V, Vp, F, F_q, F_qd) = _runtime_mesh_force(fm, t, q, qd, ramp, partials=True)
            a = H.T @ F_q + Hd.T @ F_qd
            b = H.T @ fm.e_d
            dZ = dZ - jnp.outer(Bz @ V, a @ Z) - jnp.outer(F * (Bz @ Vp), b @ Z)
        else:
            def force(qq, qqd, el=el):
                return el.generalized_force(t, qq, qqd, ramp)

            g, lin = jax.linearize(force, q, qd)
            dG = jax.vmap(lin, in_axes=1, out_axes=1)(H @ Z, Hd @ Z)
            dZ = dZ + Bz @ dG
        forces.append(g)
    if maneuver.rotating and not red.base_folded:  # node motions enter the base loads
        def base_acc(e, ed):
            u, ud = red.u_s + red.Phi_P @ e, red.Phi_P @ ed
            return red.base.add_to(jnp.zeros(m), maneuver, t, u, ud)

        dA = jax.vmap(lambda de, ded: jax.jvp(base_acc, (eta, etad), (de, ded))[1],
                      in_axes=1, out_axes=1)((s * fr.X[:m]) @ Z, (s * w) * fr.X[m:] @ Z)
        dZ = dZ + (fr.Xinv[:, m:] / (s * w)) @ dA
    return jnp.where(red.valid, dZ, 0.0), tuple(forces)


def _modal_field(t, yz, a):
    """The scaled reduced field and its variational equation in modal coordinates (the
    augmented state (y, Z); `a = (args, frame)`)."""
    args, fr = a
    y, Z = yz
    dZ, forces = _modal_tangent(t, y, Z, args, fr)
    # the field with the elements' forces of the tangent (one mesh evaluation per stage; the
    # values of _gearbox_field, whose time term is zero: this product is not differentiated)
    return reduced_vector_field(t, y, args, forces), dZ


def _modal_monodromy_times(fr, y, W, args, t0, period, n, every=None):
    """P(y) and ∂P/∂y W over `n` fixed steps from `t0`: the variational equation integrated
    with the period (the same Tsitouras steps, so the product is the derivative of the
    discrete map, to round-off), in modal coordinates. With `every`, also y at steps 0,
    every, 2·every, ..."""
    if every is None:
        yT, ZT = _fixed_steps(_modal_field, (y, fr.Xinv @ W), (args, fr), t0, period, n)
        return yT, fr.X @ ZT
    (yT, ZT), ys = _fixed_steps(_modal_field, (y, fr.Xinv @ W), (args, fr), t0, period, n,
                                record=every)
    return yT, fr.X @ ZT, ys


#: the structured monodromy product of the gearbox (periodic_orbit's `tangent_map`)
_MODAL_TANGENT = (_modal_frame, _modal_monodromy_times)


# --------------------------------------------------------------------------- periods


def without_runouts(model: Gearbox) -> Gearbox:
    """`model` with the runouts of the transmission error and of the backlash set to zero in
    every mesh (the excitation is then periodic over the common period of the meshes, one
    mesh period for a gear pair; docs/steady-state.md#periods)."""
    z = jnp.zeros(())

    def zeroed(m, get):
        gm = get(m).mesh
        return eqx.tree_at(
            lambda x: (get(x).mesh.error.runout1, get(x).mesh.error.runout2,
                       get(x).mesh.backlash.runout1, get(x).mesh.backlash.runout2),
            m, (z + 0.0 * gm.error.runout1, z + 0.0 * gm.error.runout2,
                z + 0.0 * gm.backlash.runout1, z + 0.0 * gm.backlash.runout2))

    model = zeroed(model, lambda m: m.mesh)
    for k in range(len(model.extra_meshes or ())):
        model = zeroed(model, lambda m, k=k: m.extra_meshes[k])
    return model


def _is_zero(x) -> bool:
    if isinstance(x, jax.core.Tracer):
        return False
    return float(np.asarray(x)) == 0.0


def _time_invariant(maneuver: AbstractManeuver) -> bool:
    if isinstance(maneuver, PeriodicLoad):
        return _time_invariant(maneuver.base)
    if isinstance(maneuver, LevelFlight):
        return maneuver.profile is None
    return isinstance(maneuver, RotatingBase) or bool(maneuver.steady)


@dataclasses.dataclass(frozen=True)
class _MeshTopology:
    """One mesh for the periods: its name, teeth of gears a and b, the exact spin of gear a
    per input revolution (signed) and the names of the shafts of gears a and b."""

    name: str
    z_a: int
    z_b: int
    ratio_a: Fraction
    shaft_a: str
    shaft_b: str
    gear_a: str = ""
    gear_b: str = ""


def _exact(r: float, what: str) -> Fraction:
    x = Fraction(float(r)).limit_denominator(10**6)
    if not math.isclose(float(x), float(r), rel_tol=1e-12, abs_tol=0.0):
        raise ValueError(f"excitation_periods: {what} = {float(r)!r} is not a ratio of integers; "
                         "the excitation has no common period (build the model from a "
                         "jaxgear.Train or a jaxgear.Case: its speed ratios are exact)")
    return x


def _train_topology(train) -> tuple[_MeshTopology, ...] | None:
    """Every mesh of the :class:`jaxgear.Train` `train` with the exact spin of its gear a per
    input revolution, through the meshes from the input shaft (None if a shaft is not
    reached)."""
    names = [s.name for s in train.shafts]
    ms = [(train.gear(m.gear_a)[0], train.gear(m.gear_b)[0]) for m in train.meshes]
    teeth = [(int(m.pair.teeth1), int(m.pair.teeth2)) for m in train.meshes]
    ratio: list[Fraction | None] = [None] * len(names)
    ratio[names.index(train.input_shaft)] = Fraction(1)
    changed = True
    while changed:  # through the meshes from the input shaft, exactly
        changed = False
        for (a, b), (za, zb) in zip(ms, teeth):
            if ratio[a] is not None and ratio[b] is None:
                ratio[b], changed = -ratio[a] * Fraction(za, zb), True
            elif ratio[b] is not None and ratio[a] is None:
                ratio[a], changed = -ratio[b] * Fraction(zb, za), True
    if any(r is None for r in ratio):
        return None
    return tuple(_MeshTopology(m.name, za, zb, ratio[a], names[a], names[b], m.gear_a, m.gear_b)
                 for m, (a, b), (za, zb) in zip(train.meshes, ms, teeth))


def _mesh_topology(model: Gearbox) -> tuple[_MeshTopology, ...]:
    """Every mesh of `model` with exact speed ratios from the integer tooth counts: a gear
    train's from its :class:`jaxgear.Train` (:func:`_train_topology`), a gear pair's from
    `model.teeth`."""
    from .train import Train

    if model.shaft_ratios is None:  # a gear pair: driving → driven
        z1, z2 = model.teeth
        return (_MeshTopology("mesh", int(z1), int(z2), Fraction(1), "driving", "driven"),)
    train = model.case
    names = [s.name for s in model.substructures[:model.n_shafts]]
    if isinstance(train, Train) and [s.name for s in train.shafts] == names:
        top = _train_topology(train)
        spins = {t.shaft_a: t.ratio_a for t in top or ()} | {
            t.shaft_b: -t.ratio_a * Fraction(t.z_a, t.z_b) for t in top or ()}
        if top is not None and all(math.isclose(float(spins[n]), f, rel_tol=1e-9)
                                   for n, f in zip(names, model.shaft_ratios)):
            return top
    # a model without its train: the ratios from the stored floats (checked to be rational)
    out = []
    for k, el in enumerate(model.meshes):
        g = el.mesh.geometry
        za, zb = round(float(g.z1)), round(float(g.z2))
        r = model.mesh_speed_ratios[k] if model.mesh_speed_ratios else model.shaft_ratios[0]
        nm = model.mesh_names[k] if model.mesh_names else f"mesh{k + 1}"
        out.append(_MeshTopology(nm, za, zb, _exact(r, f"mesh_speed_ratios[{k}]"),
                                 f"gear a of {nm}", f"gear b of {nm}"))
    return tuple(out)


def _orders(top: Sequence[_MeshTopology], shaft_order: Sequence[str] = ()):
    """(shaft name → signed spin, mesh name → mesh order), per input revolution."""
    shafts: dict[str, Fraction] = {}
    for t in top:
        shafts.setdefault(t.shaft_a, t.ratio_a)
        shafts.setdefault(t.shaft_b, -t.ratio_a * Fraction(t.z_a, t.z_b))
    shafts = {n: shafts[n] for n in shaft_order if n in shafts} | shafts
    return shafts, {t.name: t.z_a * abs(t.ratio_a) for t in top}


def speed_orders(model: Gearbox) -> tuple[dict[str, Fraction], dict[str, Fraction]]:
    """The exact excitation orders of `model` per input-shaft revolution, from the integer
    tooth counts (docs/steady-state.md#periods).

    **Returns:** `(shafts, meshes)`: shaft name → its spin per input revolution (signed,
    a `fractions.Fraction`; `driving`, `driven` for a gear pair; a train's shafts in its
    order), and mesh name → its mesh order (teeth per input revolution, `z_a |ρ_a|`; `mesh`
    for a gear pair).
    """
    order = [s.name for s in model.substructures[:model.n_shafts]]
    return _orders(_mesh_topology(model), order if model.shaft_ratios is not None else ())


def _sources(top: Sequence[_MeshTopology], runouts: Sequence[tuple[bool, bool]], pair: bool,
             maneuver: AbstractManeuver | None, where: str) -> list[tuple[str, Fraction, bool]]:
    """Each periodic excitation: (label, order per input revolution, is a runout), from the
    meshes `top`, whether each mesh has a runout on gear a / gear b, and the maneuver."""
    def gear(t, side):
        z, sh, g = (t.z_a, t.shaft_a, t.gear_a) if side == 1 else (t.z_b, t.shaft_b, t.gear_b)
        if pair:
            return f"the runout of the {sh} gear ({z} teeth)"
        return f"the runout of gear {g or sh} on shaft {sh} ({z} teeth)"

    out = []
    for t, (r1, r2) in zip(top, runouts):
        out.append(("the mesh" if pair else
                    f"mesh {t.name} ({t.z_a} teeth at {t.ratio_a}x the input speed)",
                    t.z_a * abs(t.ratio_a), False))
        if r1:
            out.append((gear(t, 1), abs(t.ratio_a), True))
        if r2:
            out.append((gear(t, 2), abs(t.ratio_a) * Fraction(t.z_a, t.z_b), True))
    if maneuver is not None and isinstance(maneuver, PeriodicLoad):
        order = float(maneuver.order)
        k = Fraction(order).limit_denominator(1000)
        if not math.isclose(float(k), order, rel_tol=1e-9):
            raise ValueError(
                f"{where}: PeriodicLoad order={order!r} is not a ratio of small integers "
                f"(denominator <= 1000), so the load has no common period with the mesh; "
                f"round it (e.g. order={float(k)!r})")
        out.append((f"PeriodicLoad order {k}", abs(k), False))
    return out


def _period_sources(model: Gearbox, maneuver: AbstractManeuver | None, where: str
                    ) -> list[tuple[str, Fraction, bool]]:
    """:func:`_sources` of `model` (its meshes' runouts: those not exactly zero)."""
    flags = [(not (_is_zero(el.mesh.error.runout1) and _is_zero(el.mesh.backlash.runout1)),
              not (_is_zero(el.mesh.error.runout2) and _is_zero(el.mesh.backlash.runout2)))
             for el in model.meshes]
    return _sources(_mesh_topology(model), flags, not model.mesh_names, maneuver, where)


def _common_period(orders: Sequence[Fraction]) -> Fraction:
    """The shortest common period, in input revolutions, of excitations of the given orders
    (per input revolution): the least common multiple of the periods q/p of the orders p/q,
    lcm(q)/gcd(p), exact in integers."""
    num, den = 1, 0
    for o in orders:
        o = abs(Fraction(o))
        num, den = math.lcm(num, o.denominator), math.gcd(den, o.numerator)
    return Fraction(num, den)


def _in_mesh_periods(src) -> int:
    """The common period of the sources in periods of the first (a mesh)."""
    n = _common_period([o for _, o, _ in src]) * src[0][1]
    assert n.denominator == 1, n
    return int(n)


def _periods(model: Gearbox, maneuver: AbstractManeuver | None, where: str = "excitation_periods"):
    """(the common period in first-mesh periods, the sources)."""
    src = _period_sources(model, maneuver, where)
    return _in_mesh_periods(src), src


def excitation_periods(model: Gearbox, maneuver: AbstractManeuver | None = None) -> int:
    """The period of the excitation in periods of the (first) mesh (docs/steady-state.md#periods).

    The shortest common period of every periodic excitation, exact in integers: each mesh
    (mesh order $z_a|ρ_a|$ per input revolution, $ρ_a$ the spin of its gear a over the input
    speed from the tooth counts), each runout (its shaft's order $|ρ|$), a
    :class:`jaxgear.PeriodicLoad` of engine order $k = p/q$. For a gear pair: 1 without
    runouts; a runout on shaft i adds the shaft period ($z_i$ mesh periods), both give
    lcm($z_1$, $z_2$) (the hunting-tooth period); a load of order $p/q$ gives
    $z_1q/\\gcd(p, z_1)$. Meshes that share a gear have the same mesh frequency; a compound
    shaft gives commensurate ones (:func:`speed_orders`).
    """
    return _periods(model, maneuver)[0]


def _step_factor(meshes: dict[str, Fraction]) -> Fraction:
    v = list(meshes.values())
    return max(Fraction(1), max(v) / v[0])


def _mesh_step_factor(model: Gearbox) -> Fraction:
    """The fastest mesh frequency over the first mesh's, at least 1 (the fixed steps are
    counted per period of the fastest mesh)."""
    if model.extra_meshes is None:
        return Fraction(1)
    return _step_factor(speed_orders(model)[1])


def _check_maneuver(maneuver: AbstractManeuver, where: str) -> None:
    if not _time_invariant(maneuver):
        raise ValueError(f"{where}: maneuver {type(maneuver).__name__} varies in time; a "
                         "periodic steady state needs a time-invariant base motion "
                         "(LevelFlight without profile, RotatingBase, or a PeriodicLoad on one)")


# ------------------------------------------------------------------------- outputs


def _record_every(st, n_samples):
    """The shooting's `record_every` for samples of its own steps (:func:`_sample`): the
    steps per sample when the fixed steps are a whole number per sample, else None."""
    if st.steps is None or st.steps % n_samples:
        return None
    return st.steps // n_samples


@eqx.filter_custom_jvp
def _orbit_states(y0, args, period, recorded, n, every):
    """The states at steps 0, every, 2·every, ... of the `n`-step period integration from
    `y0` (:func:`_fixed_steps`): `recorded` — the shooting's own last period integration,
    the one from the solution `y0`, kept without derivatives — as the value; the derivative
    is that of the same integration (computed only when derivatives are taken)."""
    return recorded


@_orbit_states.def_jvp
def _orbit_states_jvp(primals, tangents):
    y0, args, period, recorded, n, every = primals
    x = (y0, args, period)
    dyn, static = eqx.partition(x, eqx.is_inexact_array)
    t_dyn = jax.tree_util.tree_map(
        lambda p, t: None if p is None else (jnp.zeros_like(p) if t is None else t),
        dyn, tangents[:3], is_leaf=lambda v: v is None)

    def states(d):
        y0_, args_, period_ = eqx.combine(d, static)
        return _fixed_steps(_gearbox_field, y0_, args_, 0.0, period_, n, every=every)

    return recorded, jax.jvp(states, (dyn,), (t_dyn,))[1]


def _sample(model, maneuver, s, y0, period, n_samples, ode, steps=None, recorded=None):
    """Outputs of the orbit from y0 at n_samples equally spaced times over one period: with
    `steps` (equal steps per period) the fixed-step integration of the shooting, at least
    as many steps, a whole number per sample (`recorded`: its states at the samples, kept
    by the shooting: :func:`_record_every`, :func:`_orbit_states`); otherwise adaptive
    (`ode`)."""
    m = s.Phi.shape[1]
    ts = period * jnp.arange(float(n_samples)) / n_samples
    if recorded is not None:
        ys = _orbit_states(y0, (maneuver, s), period, recorded, steps, steps // n_samples)
    elif steps is None:
        ys, _ = _integrate(_gearbox_field, y0, (maneuver, s), 0.0,
                           period * (1 - 0.5 / n_samples), ode, ts=ts)
    else:
        every = -(-steps // n_samples)
        ys = _fixed_steps(_gearbox_field, y0, (maneuver, s), 0.0, period, every * n_samples,
                          every=every)
    eta = ys[:, :m] * _Q_SCALE
    etad = ys[:, m:] * (_Q_SCALE * s.w_ref)
    q = s.q_s[None, :] + eta @ s.Phi.T
    qdot = etad @ s.Phi.T
    etadd = jax.vmap(lambda t, e, ed: reduced_accel(maneuver, s, t, e, ed))(ts, eta, etad)
    if model.measurement_dofs is None:
        accel = jnp.zeros((n_samples, 6))
    else:
        accel = etadd @ s.Phi[np.asarray(model.measurement_dofs), :].T
    # every mesh (a gear train's in order; one dict each) and every bearing at the model's
    # speed (model_bearings: a rolling bearing's cage follows it)
    mesh_out = tuple(jax.vmap(el.outputs)(ts, q[:, np.asarray(d)], qdot[:, np.asarray(d)])
                     for el, d in zip(model.meshes, model.meshes_dofs))
    loads = jnp.stack([jax.vmap(b.load)(q, qdot, ts) for b in model_bearings(model)], axis=1)
    return ts, q, qdot, accel, mesh_out, loads


def steady_metrics(mesh: dict | Sequence[dict], bearing_loads: Float[Array, "T nb 6"],
                   accel: Float[Array, "T 6"], *, mesh_names: Sequence[str] = (),
                   bearing_names: Sequence[str] = ()) -> dict[str, Float[Array, ""]]:
    r"""The speed-sweep metrics of one period of a steady state (docs/steady-state.md#outputs).

    Over equally spaced samples of one period: `dte_rms`, `dte_std` (m),
    `mesh_force_normal_mean` (N), `dynamic_factor` = max F_n / mean F_n (1),
    `mesh_force_normal_min` (N; ≈ 0 when the teeth separate), `bearing{i}_radial_mean` and
    `bearing{i}_radial_amp` = (max − min)/2 of the radial load (N) per bearing,
    `casing_accel_x_rms` (m/s²).

    A gear train (`mesh`: one dict per mesh, `mesh_names` their names; `bearing_names`):
    the names above are those of the first mesh and the numbered bearings, and each mesh
    adds `mesh_<name>_dte_rms`, `mesh_<name>_dte_std`, `mesh_<name>_force_normal_mean`,
    `mesh_<name>_force_normal_min`, `mesh_<name>_dynamic_factor`, each bearing
    `bearing_<name>_radial_mean` and `bearing_<name>_radial_amp`.
    """
    meshes = (mesh,) if isinstance(mesh, dict) else tuple(mesh)

    def one(m):
        dte, fn = m["dte"], m["force_normal"]
        return {"dte_rms": jnp.sqrt(jnp.mean(dte**2)), "dte_std": jnp.std(dte),
                "mesh_force_normal_mean": jnp.mean(fn), "mesh_force_normal_min": jnp.min(fn),
                "dynamic_factor": jnp.max(fn) / jnp.mean(fn)}

    out = one(meshes[0])
    for i in range(bearing_loads.shape[1]):
        r = bearing_load_components(bearing_loads[:, i, :])["radial"]
        out[f"bearing{i + 1}_radial_mean"] = jnp.mean(r)
        out[f"bearing{i + 1}_radial_amp"] = 0.5 * (jnp.max(r) - jnp.min(r))
    out["casing_accel_x_rms"] = jnp.sqrt(jnp.mean(accel[:, 0] ** 2))
    for name, m in zip(mesh_names, meshes):
        for k, v in one(m).items():
            out[f"mesh_{name}_{k.removeprefix('mesh_')}"] = v
    for i, name in enumerate(bearing_names):
        for k in ("radial_mean", "radial_amp"):
            out[f"bearing_{name}_{k}"] = out[f"bearing{i + 1}_{k}"]
    return out


def _metric_names(model: Gearbox) -> dict:
    """The naming arguments of :func:`steady_metrics` for `model` (a gear train's meshes and
    bearings by name; none for a gear pair)."""
    if not model.mesh_names:
        return {}
    return {"mesh_names": tuple(model.mesh_names),
            "bearing_names": tuple(b.name for b in model.bearings)}


#: units of the :func:`steady_metrics` names (for tables); bearing names by prefix
METRIC_UNITS = {"dte_rms": "m", "dte_std": "m", "mesh_force_normal_mean": "N",
                "mesh_force_normal_min": "N", "dynamic_factor": "1", "casing_accel_x_rms": "m/s^2",
                "radial_mean": "N", "radial_amp": "N", "force_normal_mean": "N",
                "force_normal_min": "N"}


class SteadyState(eqx.Module):
    """A periodic steady state of the gearbox (docs/steady-state.md).

    **Fields:**

    - `orbit`: the :class:`PeriodicOrbit` (scaled reduced state at t = 0, Floquet
      multipliers, stability, convergence).
    - `response`: a :class:`jaxgear.Response` over one excitation period (equally spaced
      samples, t in [0, T)); `jaxgear.summarize` applies (its `f_mesh` is that of the
      model's current speed).
    - `metrics`: :func:`steady_metrics` of the period.
    - `period`: T, s; `n_mesh_periods`: T f_m (static).
    - `initial_state`: `(q0, qdot0)` on the orbit at t = 0 in full coordinates (for
      :func:`jaxgear.simulate`'s `initial_state`).
    """

    orbit: PeriodicOrbit
    response: Response
    metrics: dict
    period: Array
    initial_state: tuple
    n_mesh_periods: int = eqx.field(static=True)

    @property
    def stable(self):
        return self.orbit.stable

    @property
    def converged(self):
        return self.orbit.converged


@dataclasses.dataclass(frozen=True)
class _Settings:
    n_periods: int
    samples_per_mesh_period: int
    rtol: float
    atol: float
    ode_rtol: float
    ode_atol: float
    newton_steps: int
    max_steps: int
    method: str = "chord"
    steps: int | None = None  # equal steps per excitation period (None: adaptive)
    contraction: float = 0.05
    floquet_tol: float = 1e-3
    monodromy: str = "modal"  # the monodromy product: "modal" (structured) or "jacfwd"


#: the largest h·ω_max of the fixed-step period map (Tsit5 is stable to ≈ 3.3 on the
#: imaginary axis: 32 steps per AGB mesh period, h·ω_max = 3.26, diverged; 48, 2.17, did not)
_H_OMEGA_MAX = 2.5


def _steps(model, n_periods, steps_per_mesh_period):
    """Equal steps per excitation period: `steps_per_mesh_period` per period of the fastest
    mesh (the only mesh of a gear pair), doubled
    until h·ω_max ≤ _H_OMEGA_MAX (ω_max: the highest retained mode), so that the explicit
    method stays stable at low speed (few compilations over a sweep)."""
    if steps_per_mesh_period is None:
        return None
    try:
        w_max = float(jnp.max(model.basis_omega))
        f_m = float(model.mesh.mesh.f_m)
    except (TypeError, jax.errors.ConcretizationTypeError):
        w_max, f_m = 0.0, model.f_mesh
    fac = _mesh_step_factor(model)  # per period of the fastest mesh (a train's)
    n = steps_per_mesh_period
    while w_max / (f_m * float(fac) * n) > _H_OMEGA_MAX:
        n *= 2
    return int(n * n_periods * fac)


def _ode(period, n_periods, st: _Settings):
    return (st.ode_rtol, st.ode_atol, period / (8.0 * n_periods), st.max_steps)


def _solve(model, maneuver, y_guess, st: _Settings, J0=None, have_J0=True):
    s = _system(model, maneuver)
    f_m = model.mesh.mesh.f_m
    period = st.n_periods / f_m
    ode = _ode(period, st.n_periods, st)
    orbit = periodic_orbit(_gearbox_field, y_guess, (maneuver, s), period=period, rtol=st.rtol,
                           atol=st.atol, ode_rtol=st.ode_rtol, ode_atol=st.ode_atol,
                           dtmax=ode[2], max_steps=st.max_steps, newton_steps=st.newton_steps,
                           method=st.method, fixed_steps=st.steps, contraction=st.contraction,
                           floquet_tol=st.floquet_tol, monodromy_guess=J0, use_guess=have_J0,
                           tangent_map=_MODAL_TANGENT if st.monodromy == "modal" else None,
                           record_every=_record_every(st, st.samples_per_mesh_period
                                                      * st.n_periods))
    orbit = eqx.tree_at(lambda o: o.converged, orbit, orbit.converged & s.valid)
    return s, period, ode, orbit


def _settle(model, maneuver, y, n, st: _Settings):
    """Integrate `n` excitation periods from y (the fallback of the continuation)."""
    s = _system(model, maneuver)
    period = st.n_periods / model.mesh.mesh.f_m
    ys, _ = _integrate(_gearbox_field, y, (maneuver, s), 0.0, n * period,
                       _ode(period, st.n_periods, st))
    return ys[-1]


@eqx.filter_jit
def _steady_core(model, maneuver, y_guess, st: _Settings):
    s, period, ode, orbit = _solve(model, maneuver, y_guess, st)
    n_s = st.samples_per_mesh_period * st.n_periods
    ts, q, qdot, accel, mesh_out, loads = _sample(model, maneuver, s, orbit.y0, period, n_s, ode,
                                                  st.steps, orbit.recorded)
    # the metrics and the orbit's start in full coordinates in the same compiled program
    # (evaluated op by op afterwards they cost more than a period integration)
    metrics = steady_metrics(mesh_out, loads, accel, **_metric_names(model))
    m = model.n_modes
    q0 = s.q_s + s.Phi @ (orbit.y0[:m] * _Q_SCALE)
    qd0 = s.Phi @ (orbit.y0[m:] * _Q_SCALE * s.w_ref)
    # the Response's node histories and result code here too (op by op in steady_state they
    # cost ~0.4 ms, 3 % of a steady state)
    ni, no = model.node_dofs["power_input"], model.node_dofs["power_output"]
    nodes = (q[:, np.asarray(ni)], q[:, np.asarray(no)])
    code = RESULTS.where(orbit.converged, RESULTS.successful, RESULTS.internal_error)
    return (s, period, orbit, (ts, q, qdot, accel, mesh_out, loads), metrics, (q0, qd0),
            nodes, code)


def _settings(model, maneuver, runouts, max_periods, samples_per_mesh_period, rtol, atol,
              ode_rtol, ode_atol, newton_steps, max_steps, where, method="chord",
              steps_per_mesh_period=64):
    if runouts not in ("keep", "drop"):
        raise ValueError(f"{where}: runouts={runouts!r}; expected 'keep' or 'drop'")
    _check_maneuver(maneuver, where)
    if runouts == "drop":
        model = without_runouts(model)
    n = _check_period(model, maneuver, max_periods, where)
    for name, v in (("rtol", rtol), ("atol", atol), ("ode_rtol", ode_rtol),
                    ("ode_atol", ode_atol)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{where}: {name}={v!r} must be finite and > 0")
    if not (isinstance(samples_per_mesh_period, int) and samples_per_mesh_period >= 8):
        raise ValueError(f"{where}: samples_per_mesh_period={samples_per_mesh_period!r} must be "
                         "an integer >= 8")
    if steps_per_mesh_period is not None and not (
            isinstance(steps_per_mesh_period, int) and steps_per_mesh_period >= 8):
        raise ValueError(f"{where}: steps_per_mesh_period={steps_per_mesh_period!r} must be an "
                         "integer >= 8 or None (adaptive steps)")
    if method not in ("newton", "chord"):
        raise ValueError(f"{where}: method={method!r}; expected 'newton' or 'chord'")
    return model, _Settings(n, samples_per_mesh_period, rtol, atol, ode_rtol, ode_atol,
                            int(newton_steps), int(max_steps), method,
                            _steps(model, n, steps_per_mesh_period))


def _check_period(model, maneuver, max_periods, where) -> int:
    """The common period in mesh periods (:func:`excitation_periods`), or a one-line error
    when it is longer than `max_periods`, with its length and a way out."""
    _check_max_periods(max_periods, where)
    n, src = _periods(model, maneuver, where)
    if n <= max_periods:
        return n
    try:
        t_ms = f"{n / float(model.mesh.mesh.f_m) * 1e3:.4g} ms"
    except (TypeError, jax.errors.ConcretizationTypeError):
        t_ms = f"{n / model.f_mesh * 1e3:.4g} ms at the built speed"
    raise ValueError(_period_message(src, max_periods, where, t_ms))


def _check_max_periods(max_periods, where):
    if isinstance(max_periods, bool) or not isinstance(max_periods, int | np.integer) \
            or max_periods < 1:
        raise ValueError(f"{where}: max_periods={max_periods!r} must be an integer >= 1")


def _period_message(src, max_periods: int, where: str, t_ms: str) -> str:
    """The one-line refusal of a common period of the sources `src` above `max_periods`."""
    n = _in_mesh_periods(src)
    runouts = [lab for lab, _, r in src if r]
    dry = [x for x in src if not x[2]]
    n_dry = _in_mesh_periods(dry)
    if runouts and n_dry <= max_periods:
        why = (f"the common period of {', '.join(lab for lab, _, _ in dry)} "
               f"and {' and '.join(runouts)}"
               + (": the hunting-tooth period" if len(runouts) > 1 else ""))
        way = (f"raise max_periods to {n} (the cost grows in proportion), or pass "
               "runouts='drop' for the steady state without runouts, periodic over "
               f"{n_dry} mesh period{'s' if n_dry > 1 else ''}")
    else:
        why = "the common period of " + ", ".join(lab for lab, _, _ in dry)
        way = (f"raise max_periods to {n} (the cost grows in proportion), or choose tooth "
               "counts with larger common factors")
    return (f"{where}: the excitation repeats only after {n} mesh periods ({t_ms}; {why}), "
            f"more than max_periods={max_periods}; {way} (docs/steady-state.md#periods)")


def _mesh_frequencies(model) -> tuple[float, ...]:
    """Every mesh's frequency at the model's current speed, Hz (a gear train's; `()` for a
    gear pair; the built ones when the speed is traced)."""
    if not model.mesh_names:
        return ()
    try:
        return tuple(float(el.mesh.f_m) for el in model.meshes)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return tuple(model.mesh_frequencies)


def _check_monodromy(monodromy, where):
    if monodromy not in ("modal", "jacfwd"):
        raise ValueError(f"{where}: monodromy={monodromy!r}; expected 'modal' or 'jacfwd'")
    return monodromy


def _initial_guess(model, guess):
    m = model.n_modes
    if guess is None:
        return jnp.zeros(2 * m)
    if isinstance(guess, SteadyState):
        guess = guess.orbit.y0
    g = jnp.asarray(guess, dtype=float)
    if g.shape != (2 * m,):
        raise ValueError(f"steady_state: initial_guess has shape {g.shape}; expected "
                         f"({2 * m},) (a SteadyState or its orbit.y0)")
    return g


def steady_state(
    model: Gearbox,
    maneuver: AbstractManeuver | None = None,
    *,
    runouts: Literal["keep", "drop"] = "keep",
    max_periods: int = 64,
    initial_guess: SteadyState | Float[ArrayLike, " twom"] | None = None,
    samples_per_mesh_period: int = 64,
    rtol: float = 1e-7,
    atol: float = 1e-7,
    ode_rtol: float = 1e-8,
    ode_atol: float = 1e-8,
    newton_steps: int = 12,
    max_steps: int = 200_000,
    method: Literal["newton", "chord"] = "chord",
    steps_per_mesh_period: int | None = 64,
    monodromy: Literal["modal", "jacfwd"] = "modal",
    throw: bool = True,
) -> SteadyState:
    """The periodic steady state of `model` under a time-invariant `maneuver` (docs/steady-state.md).

    **Arguments:**

    - `model`: a built gearbox (any speed: `eqx.tree_at(lambda m: m.speed, model, w)`).
    - `maneuver`: `LevelFlight()` (default, 1 g), a `RotatingBase`, or a
      :class:`jaxgear.PeriodicLoad` on one of them.
    - `runouts`: `"keep"` (the period is the common period of mesh, shafts and load;
      :func:`excitation_periods`) or `"drop"` (:func:`without_runouts`: mesh-periodic).
    - `max_periods`: refuse (one-line error) a period longer than this many mesh periods.
    - `initial_guess`: a previous :class:`SteadyState` or its `orbit.y0` (continuation);
      default the static equilibrium.
    - `samples_per_mesh_period`: output samples per mesh period.
    - `rtol`, `atol`: Newton tolerances on the scaled state (≈ 1e-6 m units).
    - `steps_per_mesh_period`: equal steps of the period integration per mesh period
      (default 64: the discretisation moves the orbit by ~2e-5 of its largest state on the
      AGB, docs/steady-state.md#why-shooting; doubled at low speed until the explicit method is
      stable for the highest retained mode); `None`: adaptive steps to `ode_rtol`,
      `ode_atol` (forward-mode derivatives only).
    - `newton_steps`: Newton iteration limit; `max_steps`: adaptive step limit.
    - `method`: `"chord"` (the monodromy matrix kept while the residual contracts) or
      `"newton"` (a new one at every iteration); :func:`periodic_orbit`.
    - `monodromy`: how the monodromy matrix is formed with fixed steps: `"modal"` (the
      variational equation in modal coordinates, the mesh's derivative as its rank-two
      closed form) or `"jacfwd"` (forward-mode differentiation through the period); the
      same matrix to round-off (docs/steady-state.md#method-shooting).
    - `throw`: raise a one-line error when Newton did not converge (otherwise see
      `result.converged`).

    **Returns:** :class:`SteadyState`. Differentiable in the model's parameters by the
    implicit function theorem, in forward mode (`jax.jvp`, `jax.jacfwd`) and, with fixed
    steps (the default), in reverse mode (`jax.grad`).
    """
    maneuver = LevelFlight() if maneuver is None else maneuver
    model, st = _settings(model, maneuver, runouts, max_periods, samples_per_mesh_period, rtol,
                          atol, ode_rtol, ode_atol, newton_steps, max_steps, "steady_state",
                          method, steps_per_mesh_period)
    st = dataclasses.replace(st, monodromy=_check_monodromy(monodromy, "steady_state"))
    y_guess = _initial_guess(model, initial_guess)
    (s, period, orbit, (ts, q, qdot, accel, mesh_out, loads), metrics, start,
     (input_disp, output_disp), code) = _steady_core(model, maneuver, y_guess, st)
    if throw and not isinstance(orbit.converged, jax.core.Tracer) and not bool(orbit.converged):
        raise RuntimeError(
            f"steady_state: no periodic solution found at {float(model.speed) / RPM:.6g} r/min "
            f"(Newton residual {float(orbit.residual):.3g} after {int(orbit.newton_steps)} "
            "iterations); try initial_guess from a nearby speed, or integrate first")
    try:
        f_m, f1 = float(model.mesh.mesh.f_m), float(model.mesh.mesh.f1)
    except (TypeError, jax.errors.ConcretizationTypeError):
        f_m, f1 = model.f_mesh, model.f_shaft1
    z1, z2 = model.teeth
    resp = Response(ts=ts, q=q, qdot=qdot, q_static=s.q_s, accel_measurement=accel,
                    input_disp=input_disp, output_disp=output_disp,
                    bearing_loads=loads, mesh=mesh_out[0], result=code,
                    num_steps=orbit.newton_steps, f_mesh=f_m, f_shaft1=f1,
                    f_shaft2=f1 * z1 / z2, extra_meshes=mesh_out[1:] or None,
                    mesh_names=model.mesh_names, mesh_frequencies=_mesh_frequencies(model))
    return SteadyState(orbit=orbit, response=resp, metrics=metrics, period=period,
                       initial_state=start, n_mesh_periods=st.n_periods)


# ------------------------------------------------------------------------ speed sweeps


@dataclasses.dataclass(frozen=True)
class SpeedSweep:
    """Steady states against speed (docs/steady-state.md#speed-sweeps).

    **Fields:** `rpm` `(s,)` in the order swept; `direction`; `metrics`: name → `(s,)` array
    (:func:`steady_metrics`, SI; NaN where the solve failed); `stable`, `converged` `(s,)`
    bool; `max_multiplier` `(s,)` (largest Floquet multiplier modulus); `jumped` `(s,)`: the
    continuation fell back to integrating (a jump off the previous branch); `failures`:
    `(rpm, reason)` for each failed speed; `bearing_names`; `jacobians` `(s,)`: monodromy
    matrices formed at each speed (0 where the previous speed's served: the cost).
    """

    rpm: np.ndarray
    direction: str
    metrics: dict[str, np.ndarray]
    stable: np.ndarray
    converged: np.ndarray
    max_multiplier: np.ndarray
    jumped: np.ndarray
    failures: list[tuple[float, str]]
    bearing_names: tuple[str, ...] = ()
    jacobians: np.ndarray | None = None

    def to_xarray(self):
        """An `xarray.Dataset` on the coordinate `rpm` (and `direction` as an attribute)."""
        import xarray as xr

        data = {k: ("rpm", v, {"units": _unit(k)}) for k, v in self.metrics.items()}
        data["stable"] = ("rpm", self.stable)
        data["converged"] = ("rpm", self.converged)
        data["max_floquet_multiplier"] = ("rpm", self.max_multiplier, {"units": "1"})
        data["jumped"] = ("rpm", self.jumped)
        return xr.Dataset(data, coords={"rpm": ("rpm", self.rpm, {"units": "r/min"})},
                          attrs={"direction": self.direction,
                                 "bearing_names": ",".join(self.bearing_names),
                                 "definitions": "docs/steady-state.md#outputs"})


def _unit(name: str) -> str:
    for k, u in METRIC_UNITS.items():
        if name.endswith(k):
            return u
    return "1"


def check_speeds(rpm, where: str = "speed_sweep") -> np.ndarray:
    """`rpm` as a 1-D float array; one-line ValueError naming the field for an empty list,
    a non-finite or non-positive speed (a range crossing zero has one)."""
    try:
        r = np.atleast_1d(np.asarray(rpm, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{where}: rpm={rpm!r}: expected a list of speeds in r/min") from None
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"{where}: rpm is empty: give at least one speed in r/min")
    for v in r.tolist():
        if not math.isfinite(v):
            raise ValueError(f"{where}: rpm={v!r}: every speed must be finite")
    if np.any(r <= 0):
        v = float(r[r <= 0][0])
        raise ValueError(f"{where}: rpm={v!r}: every speed must be > 0 r/min (the range "
                         f"{float(r.min()):g}..{float(r.max()):g} reaches or crosses zero)" if r.max() > 0
                         else f"{where}: rpm={v!r}: every speed must be > 0 r/min")
    return r


@eqx.filter_jit
def _sweep_point(model, maneuver, y_guess, J0, have_J0, st: _Settings):
    s, period, ode, orbit = _solve(model, maneuver, y_guess, st, J0, have_J0)
    n_s = st.samples_per_mesh_period * st.n_periods
    _, _, _, accel, mesh_out, loads = _sample(model, maneuver, s, orbit.y0, period, n_s, ode,
                                              st.steps, orbit.recorded)
    return orbit, steady_metrics(mesh_out, loads, accel, **_metric_names(model)), s.valid


_settle_jit = eqx.filter_jit(_settle)


def speed_sweep(
    model: Gearbox,
    rpm: Sequence[float] | np.ndarray,
    maneuver: AbstractManeuver | None = None,
    *,
    direction: Literal["up", "down"] = "up",
    runouts: Literal["keep", "drop"] = "keep",
    max_periods: int = 64,
    settle_periods: int = 40,
    samples_per_mesh_period: int = 32,
    rtol: float = 1e-6,
    atol: float = 1e-6,
    ode_rtol: float = 1e-7,
    ode_atol: float = 1e-7,
    newton_steps: int = 16,
    max_steps: int = 200_000,
    method: Literal["newton", "chord"] = "chord",
    steps_per_mesh_period: int | None = 64,
    predictor: Literal["secant", "previous"] = "secant",
    reuse_monodromy: bool = True,
    contraction: float = 0.5,
    monodromy: Literal["modal", "jacfwd"] = "modal",
    progress: Callable[[int, float], None] | None = None,
) -> SpeedSweep:
    """Steady states over input speeds with continuation (docs/steady-state.md#speed-sweeps).

    **Arguments:**

    - `model`, `maneuver`, `runouts`, `max_periods`, tolerances, `method`,
      `steps_per_mesh_period`, `monodromy`: as :func:`steady_state`.
    - `rpm`: input speeds, r/min (finite, > 0); sorted ascending for `direction="up"`,
      descending for `"down"`.
    - `predictor`: the Newton start at each speed: `"secant"` (linear extrapolation from the
      two previous solutions, when both converged on the same branch) or `"previous"` (the
      previous solution).
    - `reuse_monodromy`: start each speed's chord iterations with the previous speed's
      monodromy matrix (updated on its dominant subspace by the Rayleigh–Ritz check of
      :func:`periodic_orbit`) instead of forming one: a speed then costs no monodromy
      matrix unless the residual stops contracting by `contraction` per iteration or the
      check fails (docs/steady-state.md#speed-sweeps). Default on: 3.6 s against 6.6 s
      with a fresh matrix at every speed for the AGB's 200 speeds (108 matrices against
      210; DTE std agreeing to 1.1e-6 relative, the largest multiplier to 1.7e-9;
      benchmarks/README.md). `False` forms one at every speed's predictor.
    - `settle_periods`: excitation periods integrated (adaptive steps to `ode_rtol`) from
      the previous solution when Newton fails or lands on an unstable orbit (then Newton is
      retried from there).
    - `progress`: optional `callback(index, rpm)` after each speed.

    **Returns:** :class:`SpeedSweep`. A speed whose solve fails is recorded in `failures`
    (speed and reason), its metrics are NaN, and the sweep continues.
    """
    r = check_speeds(rpm)
    if direction not in ("up", "down"):
        raise ValueError(f"speed_sweep: direction={direction!r}; expected 'up' or 'down'")
    if predictor not in ("secant", "previous"):
        raise ValueError(f"speed_sweep: predictor={predictor!r}; expected 'secant' or 'previous'")
    if not (isinstance(settle_periods, int) and settle_periods >= 1):
        raise ValueError(f"speed_sweep: settle_periods={settle_periods!r} must be an integer >= 1")
    if not (math.isfinite(contraction) and 0.0 < contraction < 1.0):
        raise ValueError(f"speed_sweep: contraction={contraction!r} must be in (0, 1)")
    r = np.sort(r) if direction == "up" else np.sort(r)[::-1]
    maneuver = LevelFlight() if maneuver is None else maneuver
    model, st = _settings(model, maneuver, runouts, max_periods, samples_per_mesh_period, rtol,
                          atol, ode_rtol, ode_atol, newton_steps, max_steps, "speed_sweep",
                          method, steps_per_mesh_period)
    st = dataclasses.replace(st, contraction=float(contraction),
                             monodromy=_check_monodromy(monodromy, "speed_sweep"))
    f_m0 = float(model.mesh.mesh.f_m)
    y = jnp.zeros(2 * model.n_modes)
    J_prev, have_J = jnp.zeros((y.shape[0], y.shape[0])), False
    prev = None  # (rpm, y) of the solution before the last one, on the same branch
    metrics: dict[str, list[float]] = {}
    stable, conv, mmax, jumped, failures, n_jac = [], [], [], [], [], []
    for i, x in enumerate(r):
        w = float(x) * RPM
        mi = eqx.tree_at(lambda m: m.speed, model, jnp.asarray(w))
        # the step count at this speed (the stability bound scales with 1/f_m): only the
        # doubling changes it, so a sweep compiles a few variants at most
        sti = dataclasses.replace(st, steps=_steps_at(model, st, f_m0 * w / float(model.speed),
                                                      steps_per_mesh_period))
        y_pred, J_pred = y, J_prev
        if predictor == "secant" and prev is not None:
            x_prev, y_prev, x_last, J_pp = prev
            frac = (float(x) - x_last) / (x_last - x_prev)
            y_pred = y + (y - y_prev) * frac
            if J_pp is not None:  # the monodromy matrix varies smoothly along a branch too
                J_pred = J_prev + (J_prev - J_pp) * frac
        # (the flag as an array: one compiled program whether or not the matrix is reused)
        orbit, met, static_ok = _sweep_point(mi, maneuver, y_pred, J_pred,
                                             jnp.asarray(reuse_monodromy and have_J), sti)
        o_first = orbit
        jump = False
        if not bool(static_ok):
            pass  # no dynamics to follow: the static state itself is outside the model
        elif not bool(orbit.converged) or not bool(orbit.stable):
            # past a fold (or a failure): follow the physical response, then retry Newton
            y_set = _settle_jit(mi, maneuver, y, settle_periods, sti)
            if bool(jnp.all(jnp.isfinite(y_set))):
                o2, m2, _ = _sweep_point(mi, maneuver, y_set, J_prev, jnp.asarray(False),
                                         sti)
                if bool(o2.converged) and (bool(o2.stable) or not bool(orbit.converged)):
                    orbit, met, jump = o2, m2, True
        ok = bool(orbit.converged)
        if ok:
            prev = None if jump or not conv or not conv[-1] else (
                float(r[i - 1]), y, float(x), J_prev if have_J else None)
            y = orbit.y0
            J_prev, have_J = orbit.monodromy, True
        else:
            prev = None
            have_J = False
            if not bool(static_ok):
                why = ("the static equilibrium did not converge or lies outside the model's "
                       "range (centre-distance offset beyond the mesh fit range: the input "
                       "torque P/Ω grows as the speed falls)")
            else:
                why = (f"Newton did not converge in {int(orbit.newton_steps)} iterations "
                       f"(residual {float(orbit.residual):.3g})")
            failures.append((float(x), why))
        for k, v in jax.device_get(met).items():
            metrics.setdefault(k, []).append(float(v) if ok else math.nan)
        stable.append(bool(orbit.stable) and ok)
        conv.append(ok)
        mmax.append(float(jnp.abs(orbit.multipliers[0])) if ok else math.nan)
        jumped.append(jump)
        n_jac.append(int(orbit.jacobians) + (int(o_first.jacobians) if jump else 0))
        if progress is not None:
            progress(i, float(x))
    names = tuple(b.name for b in model.bearings)
    return SpeedSweep(rpm=r, direction=direction,
                      metrics={k: np.asarray(v) for k, v in metrics.items()},
                      stable=np.asarray(stable), converged=np.asarray(conv),
                      max_multiplier=np.asarray(mmax), jumped=np.asarray(jumped),
                      failures=failures, bearing_names=names, jacobians=np.asarray(n_jac))


def _steps_at(model, st: _Settings, f_m: float, steps_per_mesh_period):
    """`_steps` at mesh frequency `f_m` (Hz) without building the model at that speed."""
    if steps_per_mesh_period is None:
        return None
    w_max = float(jnp.max(model.basis_omega))
    fac = _mesh_step_factor(model)
    n = steps_per_mesh_period
    while w_max / (f_m * float(fac) * n) > _H_OMEGA_MAX:
        n *= 2
    return int(n * st.n_periods * fac)


def sweep_figure(sweeps: Sequence[SpeedSweep], *, title: str = ""):
    """DTE fluctuation (std), dynamic factor, bearing radial load amplitude and casing
    acceleration against speed, the sweep directions overlaid (unstable points hollow); a
    matplotlib `Figure`. (The DTE RMS includes the mean, backlash plus deflection, so its
    fluctuation is shown.)"""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True, layout="constrained")
    for sw in sweeps:
        style = {"up": ("C0", "-", "^"), "down": ("C3", "--", "v")}[sw.direction]
        c, ls, mk = style
        mt = sw.metrics
        amp_keys = [k for k in mt if k.endswith("_radial_amp")]
        series = [(mt["dte_std"] * 1e6, "DTE std (fluctuation) [µm]"),
                  (mt["dynamic_factor"], "dynamic factor max F_n / mean F_n [1]"),
                  (np.nanmax(np.stack([mt[k] for k in amp_keys]), axis=0) * 1e-3
                   if amp_keys else np.zeros_like(sw.rpm), "max bearing radial load amplitude [kN]"),
                  (mt["casing_accel_x_rms"] / 9.80665, "casing acceleration x RMS [g]")]
        for ax, (v, lab) in zip(axes, series):
            ax.plot(sw.rpm, v, ls=ls, color=c, lw=1.2, label=f"sweep {sw.direction}")
            st = sw.stable
            ax.plot(sw.rpm[st], v[st], mk, color=c, ms=3)
            ax.plot(sw.rpm[~st], v[~st], mk, mfc="none", color=c, ms=4)
            ax.set_ylabel(lab, fontsize=8)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("input speed [r/min]")
    if title:
        axes[0].set_title(title)
    return fig


@eqx.filter_jit
def _osc_orbit(o, y, rtol, atol):
    return periodic_orbit(_osc_field, y, o, period=o.period, rtol=rtol, atol=atol,
                          dtmax=o.period / 32)


@eqx.filter_jit
def _osc_settle(o, y, n):
    ys, _ = _integrate(_osc_field, y, o, 0.0, n * o.period,
                       (1e-9, 1e-9, o.period / 32, 100_000))
    return ys[-1]


@eqx.filter_jit
def _osc_sample(o, y):
    ts = o.period * jnp.arange(256.0) / 256
    ys, _ = _integrate(_osc_field, y, o, 0.0, o.period * (1 - 0.5 / 256),
                       (1e-10, 1e-10, o.period / 64, 100_000), ts=ts)
    return ys[:, 0]


def oscillator_sweep(
    osc: BacklashOscillator, omegas: Sequence[float] | np.ndarray, *, settle_periods: int = 40,
    rtol: float = 1e-9, atol: float = 1e-9,
) -> dict[str, np.ndarray]:
    """Shooting continuation of the :class:`BacklashOscillator` over forcing frequencies
    `omegas` (in the given order), with the same fallback as :func:`speed_sweep`.

    **Returns:** dict with `omega`, `amplitude` ((max − min)/2 of x over a period), `x_max`,
    `stable`, `converged`, `jumped` (arrays, in the order swept).
    """
    def solve(o, y):
        return _osc_orbit(o, y, rtol, atol)

    def settle(o, y):
        return _osc_settle(o, y, settle_periods)

    sample = _osc_sample
    y = jnp.array([float(osc.f_mean + osc.b), 0.0])
    out: dict[str, list] = {k: [] for k in ("omega", "amplitude", "x_max", "stable", "converged",
                                            "jumped")}
    for w in omegas:
        o = eqx.tree_at(lambda m: m.omega, osc, jnp.asarray(float(w)))
        orbit = solve(o, y)
        jump = False
        if not bool(orbit.converged) or not bool(orbit.stable):
            o2 = solve(o, settle(o, y))
            if bool(o2.converged) and (bool(o2.stable) or not bool(orbit.converged)):
                orbit, jump = o2, True
        ok = bool(orbit.converged)
        if ok:
            y = orbit.y0
        x = sample(o, orbit.y0)
        out["omega"].append(float(w))
        out["amplitude"].append(0.5 * float(jnp.max(x) - jnp.min(x)) if ok else math.nan)
        out["x_max"].append(float(jnp.max(x)) if ok else math.nan)
        out["stable"].append(bool(orbit.stable) and ok)
        out["converged"].append(ok)
        out["jumped"].append(jump)
    return {k: np.asarray(v) for k, v in out.items()}
