r"""Static equilibrium and time integration of the coupled gearbox (docs/equations.md).

`simulate` integrates $q = q_s + Φ η$ (see `jaxgear.gearbox`): the reduced equations

$$Φ^TMΦ\,\ddot η + (Φ^TCΦ + 2ζ\,\mathrm{diag}\,ω)\,\dot η + Φ^TKΦ\,η
   = Φ^T\big(F_{torque} + F_{base}(t) + F_{mesh}(t) - K q_s\big)$$

from the static equilibrium $q_s$ (η = η̇ = 0), with diffrax. Defaults, chosen by measurement
on the built-in cases (benchmarks/): the explicit 5th-order `Tsit5` with a PID step-size
controller — the stiff part of the condensed system is cut off by the Ritz basis (modes above
`Settings.cutoff_frequency`), so the step follows the excitation (f_m and its harmonics and the
retained modes) rather than the highest FE mode, and an explicit method is cheaper per step
than an implicit one (no Jacobian factorisation). The state is scaled to micrometre-like units
so that `rtol`/`atol` are meaningful.

**Start-up.** The solve starts from the static equilibrium $q_s$ with η = η̇ = 0 and ramps the
time-varying excitation (the stiffness fluctuation about its mean, the TE and the runouts) in
with a C¹ smoothstep over the first half of the transient; from then on the element is exactly
the physical one. Switching the excitation on abruptly would ring the slow modes (the load
coupling near 135 Hz for the AGB) for longer than a short transient.

Results are sampled at a fixed rate over a window of a whole number of mesh periods that starts
after the transient. Solver failures (step limit, step-size collapse, non-finite state) raise
with a readable message when `throw=True`; with `throw=False` the `Response.result` code says
what happened, so vmapped sweeps keep going.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal, overload

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from ._linsolve import ShardableLU
from .bearing import bearing_load_components
from .gearbox import (
    BaseLoads,
    Gearbox,
    element_forces,
    model_bearings,
    nonlinear_elements,
    nonlinear_force,
)
from .maneuver import AbstractManeuver
from .results import RESULTS

__all__ = [
    "Response",
    "UnrolledTsit5",
    "sample_times",
    "simulate",
    "simulate_batch",
    "static_equilibrium",
]

_Q_SCALE = 1e-6  # state scaling: η / 1e-6 (m·√kg) is O(1) for micrometre vibration


class UnrolledTsit5(dfx.AbstractAdaptiveSolver):
    r"""Tsitouras' 5(4) Runge–Kutta method with its stages written out (the default solver).

    The same method as `diffrax.Tsit5` (its Butcher tableau, FSAL, embedded 4th-order error
    estimate and 5th-order dense output, `diffrax.Tsit5.interpolation_cls`), but each step is
    straight-line code instead of diffrax's loop over stages. Forward solves cost the same
    (within 2 %); reverse-mode differentiation is much cheaper, because the loop over stages
    is itself a checkpointed loop whose reverse pass re-runs and re-indexes the stages:
    measured on the AGB case (0.22 s, one checkpoint per step, run-time mesh force) when it was
    added, the gradient cost 3.9× the forward solve against 6.6× with `diffrax.Tsit5`
    (benchmarks/README.md). The step
    sequence differs from `diffrax.Tsit5`'s only by round-off (different summation order).
    """

    term_structure: ClassVar = dfx.AbstractTerm
    interpolation_cls: ClassVar = dfx.Tsit5.interpolation_cls

    def order(self, terms):
        return 5

    def error_order(self, terms):
        return 5

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)  # FSAL: f(t0, y0)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tab = dfx.Tsit5.tableau
        dt = t1 - t0
        f0 = solver_state
        if made_jump is not False:  # static False unless the solve has jumps
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: f0)
        # the state may be a pytree (e.g. BacksolveAdjoint's augmented state): every
        # combination is taken leaf by leaf, in the same order of operations as for an array
        tmap = jax.tree_util.tree_map

        # the increment of each stage through the term's own control and product (for an
        # ODETerm exactly dt * f, as before; the augmented terms of BacksolveAdjoint define
        # their own, so stepping them as dt * f gave a wrong adjoint)
        control = terms.contr(t0, t1)

        def scale(f):
            return terms.prod(f, control)

        def combine(base, coefs):
            cs = [float(c) for c in coefs if c != 0.0]
            sel = [k for c, k in zip(coefs, ks) if c != 0.0]
            if base is None:
                return tmap(lambda *kk: sum(c * k for c, k in zip(cs, kk)), *sel)
            return tmap(lambda y, *kk: y + sum(c * k for c, k in zip(cs, kk)), base, *sel)

        ks = [scale(f0)]
        f = f0
        for i, a in enumerate(tab.a_lower):
            yi = combine(y0, a)
            f = terms.vf(t0 + float(tab.c[i]) * dt, yi, args)
            ks.append(scale(f))
        # the last stage is at (t1, y1) (a_lower[-1] = b_sol, c[-1] = 1): its f is the FSAL
        y1 = combine(y0, tab.b_sol)
        y_error = combine(None, tab.b_error)
        dense_info = {"y0": y0, "y1": y1, "k": tmap(lambda *k: jnp.stack(k), *ks)}
        return y1, y_error, dense_info, f, dfx.RESULTS.successful


class Response(eqx.Module):
    """Time histories of one simulation (a pytree; analysis is done by functions).

    **Fields** (time axis first, `T` samples at `ts`, s):

    - `ts`: sample times, s, shape `(T,)`.
    - `q`, `qdot`: global displacements (m, rad) and velocities, shape `(T, n)`.
    - `q_static`: static equilibrium, shape `(n,)`.
    - `accel_measurement`: acceleration of the casing measurement node relative to the body
      frame (what an accelerometer measures minus the constant base acceleration), m/s²,
      shape `(T, 6)` (zero when the bearings sit on rigid ground: no casing).
    - `input_disp`, `output_disp`: the 6 DOFs of the power input / output nodes, `(T, 6)`.
    - `bearing_loads`: load `F_b` of each bearing on the casing (N, N·m), `(T, n_b, 6)`, in
      the model's bearing order.
    - `mesh`: dict of `(T,)` mesh quantities: `stiffness` (N/m), `dte` (δ along the LoA, m),
      `ste` (static TE e, m), `backlash` (half gap b, m), `deflection` (Δ_m, m),
      `force_normal`, `force_tangential`, `force_radial`, `force_axial` (N),
      `center_distance_offset` (Δa, m), `contact_stress` (Pa), `contact_length` (m).
    - `result`: a :class:`jaxgear.RESULTS` item (successful, a diffrax failure, or a state
      outside the model's range; see `jaxgear.results`); `num_steps`: accepted + rejected
      steps.
    - `f_mesh`, `f_shaft1`, `f_shaft2`: Hz (static, for spectral labels).
    - gear trains (docs/gear-trains.md): `mesh` is the first mesh's; `extra_meshes` the same
      dicts of the other meshes (None for a two-shaft model), `mesh_names` the name of every
      mesh and `mesh_frequencies` their mesh frequencies, Hz (static; `()` for a two-shaft
      model).
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T n"]
    qdot: Float[Array, "T n"]
    q_static: Float[Array, " n"]
    accel_measurement: Float[Array, "T 6"]
    input_disp: Float[Array, "T 6"]
    output_disp: Float[Array, "T 6"]
    bearing_loads: Float[Array, "T nb 6"]
    mesh: dict
    result: RESULTS | dfx.RESULTS
    num_steps: Array
    f_mesh: float = eqx.field(static=True)
    f_shaft1: float = eqx.field(static=True)
    f_shaft2: float = eqx.field(static=True)
    extra_meshes: tuple[dict, ...] | None = None
    mesh_names: tuple[str, ...] = eqx.field(static=True, default=())
    mesh_frequencies: tuple[float, ...] = eqx.field(static=True, default=())

    def bearing(self, i: int) -> dict:
        """x, y, z, radial and angle time histories of bearing `i` (1-based)."""
        return bearing_load_components(self.bearing_loads[..., i - 1, :])


# ---------------------------------------------------------------------------------- helpers


def sample_times(model: Gearbox, duration: float, transient: float, sample_rate: float) -> np.ndarray:
    """Sample times of the kept window: `transient` + a whole number of mesh periods.

    The window length is `duration` rounded to a whole number of mesh periods (at least one);
    samples are spaced `1/sample_rate` and their count is the window length times the rate,
    rounded, so the window covers whole mesh periods to within one sample.
    """
    f_m = model.f_mesh
    n_periods = max(1, round(duration * f_m))
    window = n_periods / f_m
    n = max(8, round(window * sample_rate))
    return transient + np.arange(n) / sample_rate


_S = 2.0**-20  # Newton unknown q / 2^-20 (~1 µm): a power of two, so the scaling is exact
# Newton iteration limit of the static equilibrium. A journal inside a bearing clearance
# starts where every contact is open and the tangent is only the residual stiffness (1e-4 of
# the loaded one): the first steps overshoot deep into the contacts and Newton walks back at
# (1 − 1/n) of the excess per step (n = 3/2 ball), several times while contacts switch. The
# rig with 30 µm clearance on the centrifuge arm needs 23–86 steps (47 at rest), so 50
# failed there; converged solves stop early, so the limit costs nothing otherwise.
_NEWTON_STEPS = 200


def _static(model: Gearbox, maneuver: AbstractManeuver, t, rtol, atol, max_steps):
    """Static equilibrium and its result code: the one implementation, for
    :func:`static_equilibrium` and the solve's start (`reduce_system`)."""
    K = model.stiffness_matrix()
    n = model.n_dof
    zeros = jnp.zeros(n)
    t = jnp.asarray(t, dtype=float)
    base = model.base_loads()
    idx = np.asarray(base.idx)
    # the base loads are affine in q: F_base(q) = F0 + B q (B = 0 without base rotation)
    F0 = model.torque_vector() + base(maneuver, t, zeros[idx], zeros[idx])
    if maneuver.rotating:
        B = jax.jacfwd(lambda q: base(maneuver, t, q[idx], zeros[idx]))(zeros)
        K = K - B
    elements = nonlinear_elements(model)

    def residual(q, args):
        K, F0 = args
        return K @ q - F0 - nonlinear_force(elements, t, q, zeros, static=True)

    # linear start: mesh as a linear spring k̄ V Vᵀ preloaded by the backlash (every mesh of
    # a gear train)
    K_start, F_start = K, jnp.zeros_like(F0)
    for el, dofs in zip(model.meshes, model.meshes_dofs):
        md = np.asarray(dofs)
        K_start = K_start.at[np.ix_(md, md)].add(el.linearised_stiffness(jnp.zeros(())))
        F_start = F_start.at[md].add(el.preload_vector())
    q = jnp.linalg.solve(K_start, F0 + F_start)
    q_start = jax.lax.stop_gradient(q)
    # scaled units for one rtol/atol pair: q / 2^-20 m, residual / a power of two near the
    # load scale (both exact)
    f_ref = jax.lax.stop_gradient(
        2.0 ** jnp.round(jnp.log2(jnp.maximum(jnp.max(jnp.abs(F0)), 1.0))))

    def scaled(z, args):
        return residual(z * _S, args) / f_ref

    # ShardableLU: lineax's LU, usable inside jax.shard_map too (sharded sweeps; see
    # jaxgear/_linsolve.py)
    # the tolerances cannot be tighter than the arithmetic: in float32 (eps 1.2e-7) the
    # Newton steps and the scaled residual stall at ~1e-4…1e-3 (float64: 1e4 eps = 2e-12, so the
    # default 1e-10 is kept unchanged)
    floor = 1e4 * float(jnp.finfo(K.dtype).eps)
    sol = optx.root_find(
        scaled,
        optx.Newton(rtol=max(rtol, floor), atol=max(atol, floor), linear_solver=ShardableLU()),
        q_start / _S,
        args=(K, F0),
        max_steps=max_steps,
        adjoint=optx.ImplicitAdjoint(linear_solver=ShardableLU()),
        throw=False,
    )
    q = sol.value * _S
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(q))
    result = RESULTS.where(ok, RESULTS.successful, RESULTS.static_equilibrium_failed)
    return q, result


@overload
def static_equilibrium(
    model: Gearbox, maneuver: AbstractManeuver, *, t: Float[ArrayLike, ""] = 0.0,
    rtol: float = 1e-10, atol: float = 1e-10, max_steps: int = _NEWTON_STEPS,
    throw: Literal[True] = True,
) -> Float[Array, " n"]: ...


@overload
def static_equilibrium(
    model: Gearbox, maneuver: AbstractManeuver, *, t: Float[ArrayLike, ""] = 0.0,
    rtol: float = 1e-10, atol: float = 1e-10, max_steps: int = _NEWTON_STEPS,
    throw: Literal[False],
) -> tuple[Float[Array, " n"], RESULTS]: ...


def static_equilibrium(
    model: Gearbox,
    maneuver: AbstractManeuver,
    *,
    t: Float[ArrayLike, ""] = 0.0,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = _NEWTON_STEPS,
    throw: bool = True,
) -> Float[Array, " n"] | tuple[Float[Array, " n"], RESULTS]:
    r"""Static equilibrium under the mean loads at time `t` (Newton, docs/equations.md).

    Solves $K q - F_{torque} - F_{base}(t, q) - F_{nl,mean}(q) = 0$ with the phase-averaged
    mesh stiffness at the instantaneous centre distance and the smoothed dead zone (no TE,
    no damping) and every nonlinear bearing's force: `optimistix.root_find` with Newton's
    method from the linear solution with the mesh in contact. Converged when successive iterates agree to `rtol`/`atol` in units of
    2⁻²⁰ m (≈ 1 µm) and the residual is below `atol` of the load scale; differentiated by the
    implicit function theorem (`optimistix.ImplicitAdjoint`), so gradients do not depend on
    the iterations. (`simulate` starts from this same solve.)

    **Arguments:**

    - `model`, `maneuver`: the gearbox and the base motion.
    - `t`: time at which the maneuver's loads are taken, s.
    - `rtol`, `atol`: Newton tolerances (scaled units, above).
    - `max_steps`: Newton iteration limit (200; a journal inside a bearing clearance needs
      tens of steps, see `_NEWTON_STEPS`).
    - `throw`: raise (also under `jit`) when Newton did not converge; with `throw=False`
      nothing raises and the result code is returned with the solution.

    **Returns:** `q_s`, shape `(n,)`; with `throw=False` the pair `(q_s, result)`, `result`
    being `jaxgear.RESULTS.successful` or `RESULTS.static_equilibrium_failed`.
    """
    return _static_jit(model, maneuver, t, rtol, atol, max_steps, bool(throw))


@eqx.filter_jit
def _static_jit(model, maneuver, t, rtol, atol, max_steps, throw):
    q, result = _static(model, maneuver, t, rtol, atol, max_steps)
    if not throw:
        return q, result
    return eqx.error_if(q, result == RESULTS.static_equilibrium_failed,
                        "jaxgear.static_equilibrium: " + RESULTS[RESULTS.static_equilibrium_failed])


def inverse(A: Float[Array, "k k"]) -> Float[Array, "k k"]:
    """The inverse of a small dense matrix, column by column: one LU factorisation
    (`jax.scipy.linalg.lu_factor`) and a `lax.map` of single-vector `lu_solve`s.

    The same arithmetic as `jnp.linalg.inv` (LU with partial pivoting, forward and back
    substitution) column by column, so the inverse agrees with it to round-off; but every
    substitution is a matrix–vector (level-2) LAPACK/BLAS call. `jnp.linalg.inv` solves all
    columns at once, a level-3 call that the multi-threaded OpenBLAS behind jaxlib's CPU
    kernels runs on its thread pool: measured on the 2-core machine with other processes
    running, 24–44 ms for a 43 × 43 or 86 × 86 inverse instead of 0.05–0.25 ms (0.11 ms with
    `OPENBLAS_NUM_THREADS=1`), while this form took 0.1–0.6 ms either way. `jnp.linalg.inv`
    was most of the reduced system's set-up (benchmarks/README.md, steady state and speed sweeps).
    """
    lu_piv = jax.scipy.linalg.lu_factor(A)
    eye = jnp.eye(A.shape[0], dtype=A.dtype)
    return jax.lax.map(lambda e: jax.scipy.linalg.lu_solve(lu_piv, e), eye).T


def startup_ramp(t, t_ramp):
    """Smooth start-up ramp 0 → 1 over [0, t_ramp] (C¹ smoothstep; exactly 1 afterwards)."""
    x = jnp.clip(t / jnp.maximum(t_ramp, 1e-30), 0.0, 1.0)
    return jnp.where(t_ramp > 0, x * x * (3.0 - 2.0 * x), 1.0)


class ReducedSystem(eqx.Module):
    """The reduced system, assembled once per solve (inside jit); the `args` of the ODE.

    Everything the right-hand side needs is pre-multiplied by $(Φ^TMΦ)^{-1}$, so that one
    evaluation is a handful of small dense products (the solver's per-step cost is dominated
    by the number of XLA operations, not by flops; benchmarks/).
    """

    t_ramp: Array
    Phi: Array
    q_s: Array
    A_lin: Array  # M_r⁻¹ [K_r  C_r] (+ steady rotating-frame terms), (m, 2m)
    c: Array  # M_r⁻¹ Φᵀ (K q_s − T) (+ steady base loads), (m,)
    base: BaseLoads  # the base-load operator projected by M_r⁻¹ Φᵀ
    Phi_P: Array  # Φ rows of the node translations (3k, m)
    u_s: Array  # static node translations (3k,)
    elements: tuple  # the nonlinear elements (run-time mesh form first)
    el_q_s: tuple  # q_s on each element's DOFs
    el_Phi: tuple  # Φ rows of each element's DOFs
    el_B: tuple  # M_r⁻¹ Φ_eᵀ of each element
    result: RESULTS  # of the static equilibrium
    valid: Array  # static equilibrium converged, inside the model's range (else the ODE is η̇ = 0)
    w_ref: float = eqx.field(static=True)
    base_folded: bool = eqx.field(static=True, default=False)  # steady maneuver folded in
    load_B: Array | None = None  # M_r⁻¹ Φ_nodeᵀ of a periodic external load (PeriodicLoad)
    speed: Array | None = None  # the driving-shaft speed (external load frequency)


def reduce_system(model: Gearbox, maneuver: AbstractManeuver, t_ramp) -> ReducedSystem:
    # the basis is a leaf: constant for every stored parameter, and differentiable when the
    # geometry rebuilds it (jaxgear.geometry)
    Phi = model.basis
    M = model.mass_matrix()
    K = model.stiffness_matrix()
    C = model.damping_matrix()
    q_s, result = _static(model, maneuver, 0.0, 1e-10, 1e-10, _NEWTON_STEPS)
    Mr = Phi.T @ M @ Phi
    Kr = Phi.T @ K @ Phi
    omega = model.basis_omega
    Cr = Phi.T @ C @ Phi + 2.0 * model.modal_damping_ratio * jnp.diag(omega)
    Minv = inverse(Mr)  # (not jnp.linalg.inv: see `inverse`)
    A_lin = Minv @ jnp.concatenate([Kr, Cr], axis=1)
    c = Minv @ (Phi.T @ (K @ q_s - model.torque_vector()))
    base = model.base_loads().project(Minv, Phi)
    flat = np.asarray(base.idx)
    Phi_P = Phi[flat, :]
    u_s = q_s[flat]
    folded = bool(maneuver.steady)
    if folded:
        # constant a_eff, Ω, Ω̇: the base loads at u = u_s + Φ_P η, u̇ = Φ_P η̇ are affine in
        # (η, η̇): fold them into c and A_lin once per solve
        c, A_lin = base.fold(c, A_lin, maneuver, u_s, Phi_P)
    elements = nonlinear_elements(model, runtime=True)
    el_idx = [np.asarray(e.dofs) for e in elements]
    valid = result == RESULTS.successful
    for el, dofs in zip(model.meshes, model.meshes_dofs):  # every mesh inside its fits' range
        da_s = el.mesh.center_distance_offset(q_s[np.asarray(dofs)])
        valid = valid & (jnp.abs(da_s) <= el.da_max)
    load_B = None
    if maneuver.forced:  # a periodic external load on one node (maneuver.PeriodicLoad)
        load_B = Minv @ Phi[np.asarray(model.node_dofs[maneuver.node]), :].T
    return ReducedSystem(
        t_ramp=jnp.asarray(t_ramp, dtype=float),
        Phi=Phi,
        q_s=q_s,
        A_lin=A_lin,
        c=c,
        base=base,
        Phi_P=Phi_P,
        u_s=u_s,
        elements=elements,
        el_q_s=tuple(q_s[i] for i in el_idx),
        el_Phi=tuple(Phi[i, :] for i in el_idx),
        el_B=tuple(Minv @ Phi[i, :].T for i in el_idx),
        result=result,
        valid=valid,
        w_ref=2.0 * math.pi * model.f_mesh,
        base_folded=folded,
        load_B=load_B,
        speed=model.speed,
    )


def reduced_accel(maneuver, red: ReducedSystem, t, eta, etad, forces=None):
    """η̈ of the reduced equations (module docstring) at time `t`; `forces`: the nonlinear
    elements' generalised forces when the caller has them already (one per element, as
    `element_forces` returns them at these states)."""
    acc = -red.c - red.A_lin @ jnp.concatenate([eta, etad])
    if not red.base_folded:  # a steady maneuver has its base loads in c and A_lin (reduce_system)
        if maneuver.rotating:  # the node translations enter the rotating-frame terms only
            u, ud = red.u_s + red.Phi_P @ eta, red.Phi_P @ etad
        else:
            u = ud = red.u_s
        acc = red.base.add_to(acc, maneuver, t, u, ud)
    if maneuver.forced:  # zero-mean periodic external load (maneuver.PeriodicLoad)
        acc = acc + red.load_B @ maneuver.external_load(t, red.speed)
    if forces is None:
        states = [(q0 + P @ eta, P @ etad) for q0, P in zip(red.el_q_s, red.el_Phi)]
        forces = element_forces(red.elements, t, states, startup_ramp(t, red.t_ramp))
    for B, g in zip(red.el_B, forces):
        acc = acc + B @ g
    return acc


def reduced_vector_field(t, y, args, forces=None):
    """The scaled first-order ODE of the reduced system; `args = (maneuver, reduced)`;
    `forces`: as :func:`reduced_accel`."""
    maneuver, red = args
    m = red.Phi.shape[1]
    w_ref = red.w_ref
    eta = y[:m] * _Q_SCALE
    etad = y[m:] * (_Q_SCALE * w_ref)
    etadd = reduced_accel(maneuver, red, t, eta, etad, forces)
    f = jnp.concatenate([y[m:] * w_ref, etadd / (_Q_SCALE * w_ref)])
    # a static state outside the model's range is reported (RESULTS); integrate nothing then
    return jnp.where(red.valid, f, 0.0)


_batched_vector_field = eqx.filter_vmap(reduced_vector_field, in_axes=(None, 0, 0))


# --------------------------------------------------------------------------------- simulate


def simulate(
    model: Gearbox,
    maneuver: AbstractManeuver,
    *,
    duration: float | None = None,
    transient: float | None = None,
    sample_rate: float | None = None,
    solver: dfx.AbstractSolver | None = None,
    stepsize_controller: dfx.AbstractStepSizeController | None = None,
    adjoint: dfx.AbstractAdjoint | None = None,
    max_steps: int | None = None,
    dt0: float | None = None,
    throw: bool = True,
    progress: bool = False,
    initial_state: tuple[Float[ArrayLike, " n"], Float[ArrayLike, " n"]] | None = None,
) -> Response:
    """Simulate `model` under `maneuver` from its static equilibrium (docs/equations.md, docs/outputs.md).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `maneuver`: a :class:`jaxgear.AbstractManeuver` (`LevelFlight`, `RotatingBase`, ...).
    - `duration`: kept window, s (rounded to whole mesh periods); default from the case.
    - `transient`: time simulated and discarded before the window, s.
    - `sample_rate`: output sampling rate, Hz.
    - `solver`, `stepsize_controller`, `adjoint`: diffrax objects; defaults
      :class:`UnrolledTsit5` (Tsit5),
      `PIDController(rtol, atol)` from the case settings, `RecursiveCheckpointAdjoint()`.
      The reduced system reaches the vector field through diffrax's `args` (a pytree of
      arrays) and the default solver steps pytree states, so other adjoints run:
      `ForwardMode` (forward-mode derivatives) agrees with the default to round-off;
      `BacksolveAdjoint` (the continuous adjoint, solved backwards: memory independent of
      the step count) agrees to the integration error (tests/test_adjoints.py).
    - `max_steps`: solver step limit.
    - `dt0`: initial step, s (the step of a `diffrax.ConstantStepSize` controller); default
      `0.02 / f_m`.
    - `throw`: raise (also under `jit`) with a one-line message when the result is not
      successful; with `throw=False` nothing raises and `Response.result` says what happened
      (:class:`jaxgear.RESULTS`, :func:`jaxgear.result_message`).
    - `progress`: show a diffrax progress bar (tqdm).
    - `initial_state`: `(q0, qdot0)` at t = 0 in full coordinates (m, rad; m/s, rad/s),
      shape `(n,)` each, instead of the static equilibrium; projected M-orthogonally onto
      the Ritz basis about the static state (docs/steady-state.md#initial-state). The
      excitation is then not ramped in (it is fully on from t = 0).

    **Returns:** a :class:`Response`.
    """
    args = _solve_settings(model, duration, transient, sample_rate, solver, stepsize_controller,
                           adjoint, max_steps, dt0, progress)
    if initial_state is not None:
        q0, qd0 = (jnp.asarray(x, dtype=float) for x in initial_state)
        if q0.shape != (model.n_dof,) or qd0.shape != (model.n_dof,):
            raise ValueError(f"simulate: initial_state has shapes {q0.shape}, {qd0.shape}; "
                             f"expected ({model.n_dof},) each (q0, qdot0)")
        initial_state = (q0, qd0)
    return _simulate(model, maneuver, *args[:5], throw, *args[5:], initial_state=initial_state)


def simulate_batch(model: Gearbox, maneuvers: AbstractManeuver, **settings) -> Response:
    """Simulate a batch of maneuvers as one ODE (used by `jaxgear.sweep`).

    `maneuvers` has array fields with a leading batch axis (e.g.
    `eqx.filter_vmap(lambda a: jg.LevelFlight(a))(accels)`). The cases share one adaptive
    step sequence (error norm over all cases) and the right-hand side is vmapped inside it;
    with a fixed step the result equals separate `simulate` calls to round-off. Keyword
    settings as for :func:`simulate`. **Returns:** a batched :class:`Response`.
    """
    throw = settings.pop("throw", True)
    keys = ("duration", "transient", "sample_rate", "solver", "stepsize_controller", "adjoint",
            "max_steps", "dt0", "progress")
    unknown = set(settings) - set(keys)
    if unknown:
        raise TypeError(f"simulate_batch: unknown settings {sorted(unknown)}")
    args = _solve_settings(model, *(settings.get(k) for k in keys[:-1]),
                           settings.get("progress", False))
    return _simulate(model, maneuvers, *args[:5], throw, *args[5:], batched=True)


def _solve_settings(model, duration, transient, sample_rate, solver, stepsize_controller,
                    adjoint, max_steps, dt0, progress):
    s = model.settings
    duration = s.duration if duration is None else float(duration)
    transient = s.transient if transient is None else float(transient)
    sample_rate = s.sample_rate if sample_rate is None else float(sample_rate)
    for name, v in (("duration", duration), ("sample_rate", sample_rate)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"simulate: {name}={v!r} must be > 0")
    if not (math.isfinite(transient) and transient >= 0):
        raise ValueError(f"simulate: transient={transient!r} must be >= 0")
    ts = jnp.asarray(sample_times(model, duration, transient, sample_rate))
    solver = UnrolledTsit5() if solver is None else solver
    if stepsize_controller is None:
        stepsize_controller = dfx.PIDController(
            rtol=s.rtol, atol=s.atol, pcoeff=0.3, icoeff=0.4, dtmax=0.25 / model.f_mesh
        )
    adjoint = dfx.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    max_steps = s.max_steps if max_steps is None else int(max_steps)
    meter = dfx.TqdmProgressMeter() if progress else dfx.NoProgressMeter()
    dt0 = 0.02 / model.f_mesh if dt0 is None else float(dt0)
    if not (math.isfinite(dt0) and dt0 > 0):
        raise ValueError(f"simulate: dt0={dt0!r} must be > 0")
    return ts, solver, stepsize_controller, adjoint, max_steps, meter, dt0


@eqx.filter_jit
def _simulate(model, maneuver, ts, solver, controller, adjoint, max_steps, throw, meter, dt0,
              batched=False, initial_state=None):
    # the excitation (stiffness fluctuation, TE, runout) is ramped in over the first half of
    # the transient, so the start from the static equilibrium does not ring the slow modes
    m = model.n_modes
    if batched:
        # one ODE for the whole batch (state (B, 2m)): a single adaptive step sequence with
        # the error norm over all cases, so the loop predicate is not batched (a vmapped
        # while loop would select every loop-carried buffer at every step)
        red = eqx.filter_vmap(lambda man: reduce_system(model, man, 0.5 * ts[0]))(maneuver)
        y0 = jnp.zeros((red.q_s.shape[0], 2 * m))
        term = dfx.ODETerm(_batched_vector_field)
    elif initial_state is None:
        red = reduce_system(model, maneuver, 0.5 * ts[0])
        y0 = jnp.zeros(2 * m)
        term = dfx.ODETerm(reduced_vector_field)
    else:  # a given state at t = 0: no start-up ramp, η₀ = (ΦᵀMΦ)⁻¹ΦᵀM(q₀ − q_s)
        red = reduce_system(model, maneuver, 0.0)
        PM = red.Phi.T @ model.mass_matrix()
        Mr = PM @ red.Phi
        eta0 = jnp.linalg.solve(Mr, PM @ (initial_state[0] - red.q_s))
        etad0 = jnp.linalg.solve(Mr, PM @ initial_state[1])
        y0 = jnp.concatenate([eta0 / _Q_SCALE, etad0 / (_Q_SCALE * red.w_ref)])
        term = dfx.ODETerm(reduced_vector_field)
    sol = dfx.diffeqsolve(
        term,
        solver,
        t0=0.0,
        t1=ts[-1],
        dt0=dt0,
        y0=y0,
        args=(maneuver, red),
        saveat=dfx.SaveAt(ts=ts),
        stepsize_controller=controller,
        adjoint=adjoint,
        max_steps=max_steps,
        throw=False,
        progress_meter=meter,
    )
    w_ref = 2.0 * jnp.pi * model.f_mesh
    eta = sol.ys[..., :m] * _Q_SCALE
    etad = sol.ys[..., m:] * (_Q_SCALE * w_ref)
    if batched:
        post = lambda man, r, e, ed: _postprocess(model, man, r, ts, e, ed, sol)
        res = eqx.filter_vmap(post, in_axes=(0, 0, 1, 1))(maneuver, red, eta, etad)
    else:
        res = _postprocess(model, maneuver, red, ts, eta, etad, sol)
    if throw:
        res = _raise_on_failure(res)
    return res


def _result_code(model, red, sol_result, q, mesh_out, extra=()) -> RESULTS:
    """The first failure of the solve (jaxgear.results docstring), or successful (`extra`:
    the outputs of a gear train's other meshes, checked like the first)."""
    outs = (mesh_out, *extra)
    da_bad = ~red.valid
    neg = {"stiffness": False, "contact_length": False, "backlash": False}
    for el, o in zip(model.meshes, outs):
        da_bad = da_bad | (jnp.max(jnp.abs(o["center_distance_offset"])) > el.da_max)
        neg = {k: v | (jnp.min(o[k]) < 0.0) for k, v in neg.items()}
    checks = (
        (red.result != RESULTS.successful, RESULTS.static_equilibrium_failed),
        (da_bad, RESULTS.center_distance_out_of_range),
        (None, RESULTS.promote(sol_result)),
        (~jnp.all(jnp.isfinite(q)), RESULTS.nonfinite_state),
        (neg["stiffness"], RESULTS.negative_mesh_stiffness),
        (neg["contact_length"], RESULTS.negative_contact_length),
        (neg["backlash"], RESULTS.negative_backlash),
    )
    result = RESULTS.successful
    for bad, code in reversed(checks):  # the first check that fails wins
        if bad is None:  # the solver's own code
            bad = code != RESULTS.successful
        result = RESULTS.where(bad, code, result)
    return result


def _raise_on_failure(res: Response) -> Response:
    """`throw=True`: raise with the one-line message of the first failure.

    The check is attached to the (small) step count, not to the time histories, so that it
    costs nothing in proportion to the output size.
    """
    names = ("max_steps_reached", "dt_min_reached", "max_steps_rejected", "internal_error",
             "static_equilibrium_failed", "nonfinite_state", "center_distance_out_of_range",
             "negative_mesh_stiffness", "negative_contact_length", "negative_backlash")
    codes = [getattr(RESULTS, name) for name in names]
    msgs = tuple("jaxgear.simulate: " + " ".join(RESULTS[c].split()) for c in codes)
    msgs = msgs + ("jaxgear.simulate: the solve failed",)
    hit = jnp.stack([res.result == c for c in codes], axis=-1)
    index = jnp.where(jnp.any(hit, axis=-1), jnp.argmax(hit, axis=-1), len(codes))
    steps = eqx.branched_error_if(res.num_steps, res.result != RESULTS.successful, index, msgs)
    return eqx.tree_at(lambda r: r.num_steps, res, steps)


def _postprocess(model, maneuver, red, ts, eta, etad, sol) -> Response:
    Phi = red.Phi
    q = red.q_s[None, :] + eta @ Phi.T
    qdot = etad @ Phi.T
    etadd = jax.vmap(lambda t, e, ed: reduced_accel(maneuver, red, t, e, ed))(ts, eta, etad)
    if model.measurement_dofs is None:  # rigid ground: no casing, no accelerometer
        accel = jnp.zeros((ts.shape[0], 6))
    else:
        accel = etadd @ Phi[np.asarray(model.measurement_dofs), :].T
    md = np.asarray(model.mesh_dofs)
    mesh_out = jax.vmap(model.mesh.outputs)(ts, q[:, md], qdot[:, md])
    extra = tuple(jax.vmap(el.outputs)(ts, q[:, np.asarray(d)], qdot[:, np.asarray(d)])
                  for el, d in zip(model.meshes[1:], model.extra_mesh_dofs))

    loads = jnp.stack([jax.vmap(b.load)(q, qdot, ts) for b in model_bearings(model)], axis=1)
    ni, no = model.node_dofs["power_input"], model.node_dofs["power_output"]
    return Response(
        ts=ts,
        q=q,
        qdot=qdot,
        q_static=red.q_s,
        accel_measurement=accel,
        input_disp=q[:, np.asarray(ni)],
        output_disp=q[:, np.asarray(no)],
        bearing_loads=loads,
        mesh=mesh_out,
        result=_result_code(model, red, sol.result, q, mesh_out, extra),
        num_steps=sol.stats["num_steps"],
        f_mesh=model.f_mesh,
        f_shaft1=model.f_shaft1,
        f_shaft2=model.f_shaft2,
        extra_meshes=extra or None,
        mesh_names=model.mesh_names,
        mesh_frequencies=model.mesh_frequencies,
    )
