r"""Run-time form of the mesh force for the solver: cheap to evaluate and to differentiate.

:meth:`jaxgear.gear.mesh.GearMesh.force` is the reference implementation of docs/gear-mesh.md (it
also returns every intermediate quantity for the outputs). Inside the time integration only
the generalised force $Q(t, q, \dot q) = -F_n V(\Delta a)$ on the 12 mesh DOFs is needed, and
reverse-mode differentiation through the solve evaluates its vector–Jacobian product at every
stage of every step. Automatic differentiation of the reference costs ~4× its own evaluation
(the chain has ~50 small XLA operations, each paying a fixed overhead on the CPU), which made
a gradient cost ~6× the forward solve (benchmarks/README.md); measured on the AGB element:
reference force 3.7 µs, its VJP 13 µs; run-time force 1.5 µs, its VJP 1.9 µs.
:class:`RuntimeMesh` evaluates the same $Q$ with

- the centre-distance dependence of the geometry — the projection vector $V(\Delta a)$,
  $n\cdot e_c$ and the involute half-gap change $\tfrac12\Delta j_{bn}(\Delta a)$ — as
  Chebyshev series in $\Delta a$ on $|\Delta a| \le \Delta a_{max}$, fitted from the exact
  functions when the solve is set up (so still differentiable in the geometry); with
  `n_cheb = 6` terms the fit error is at round-off level (these functions vary by ~1e-3 of
  themselves over the range; tested);
- for a stiffness model that gives a phase table (`AbstractMeshStiffness.phase_table`: the
  fitted run-time stiffness `FourierMeshStiffness`), the phase series of each
  Chebyshev term tabulated on 2048 points per mesh period with its phase derivative and
  interpolated by cubic Hermite polynomials (a gather instead of cos/sin of ~50 harmonics at
  every call; interpolation error < 1e-10 of the stiffness, tested);
- a hand-written JVP rule (`equinox.filter_custom_jvp`): the partial derivatives of $F_n$
  with respect to $q$ and $\dot q$ are formed in closed form (below) next to $F_n$, so the
  tangent map — and its transpose, which reverse mode uses — is a few dot products.
  Tangents of the mesh parameters themselves (damping, TE, backlash, stiffness fit: when a
  sensitivity is taken with respect to them) go through ordinary automatic differentiation
  of the same formulas, so every derivative stays exact.

Time `t` and the start-up ramp enter as constants (`stop_gradient`): the solver's time
points are not differentiated (diffrax holds the step sizes fixed under differentiation), so
no derivative through them is ever needed.

**The closed form.** With $e_d$ the 12-vector with $\Delta a = e_d\cdot q$, the gap
coordinate $x = V(\Delta a)\cdot q + \Delta a\,n_c(\Delta a) - \rho e(t)$ (ρ the ramp),
$w = \partial x/\partial q = V + (V'\cdot q + n_c + \Delta a\,n_c')e_d$,
$\dot x = w\cdot\dot q - \rho\dot e$, the half gap $b = b_0 + \rho r(t) + b_g(\Delta a)$,
$\dot b = \rho\dot r + b_g'\,\dot{\Delta a}$, $D = D_\varepsilon(x; b)$, gate
$G = \partial D/\partial x$, $D_b = \partial D/\partial b$,
$\dot\Delta = G\dot x + D_b\dot b$, $k = \rho k_m(\phi, \Delta a) + (1 - \rho)\bar k_m(\Delta a)$,
$F_n = kD + c_m\dot\Delta$:

$$\frac{\partial F_n}{\partial \dot q} = c_m (G w + D_b b_g' e_d),\qquad
\frac{\partial F_n}{\partial q} = k'D\,e_d + k(Gw + D_b b_g' e_d) + c_m\frac{\partial\dot\Delta}{\partial q},$$
$$\frac{\partial\dot\Delta}{\partial q} = (G_x\dot x + D_{b,x}\dot b)\,w
  + (G_b\dot x + D_{b,b}\dot b)\,b_g' e_d + G\,\frac{\partial\dot x}{\partial q}
  + D_b b_g''\dot{\Delta a}\,e_d,\quad
\frac{\partial\dot x}{\partial q} = (V'\cdot\dot q)e_d + \dot{\Delta a}\,V'
  + \dot{\Delta a}(V''\cdot q + 2n_c' + \Delta a\,n_c'')e_d,$$

and $dQ = -V(\partial_q F_n\cdot dq + \partial_{\dot q}F_n\cdot d\dot q) - F_n V'(e_d\cdot dq)$.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .geometry import backlash_change
from .mesh import GearMesh

_K_TABLE_POINTS = 2048

__all__ = ["RuntimeMesh"]


def _cheb_nodes(n: int) -> np.ndarray:
    return np.cos(np.pi * (np.arange(n) + 0.5) / n)


def _cheb_matrix(x: np.ndarray, n: int) -> np.ndarray:
    T = np.zeros((x.shape[0], n))
    T[:, 0] = 1.0
    if n > 1:
        T[:, 1] = x
    for j in range(2, n):
        T[:, j] = 2.0 * x * T[:, j - 1] - T[:, j - 2]
    return T


def _cheb_to_monomial(n: int) -> np.ndarray:
    """M with T_j(x) = Σ_i M[j, i] x^i (j, i < n)."""
    M = np.zeros((n, n))
    M[0, 0] = 1.0
    if n > 1:
        M[1, 1] = 1.0
    for j in range(2, n):
        M[j, 1:] = 2.0 * M[j - 1, :-1]
        M[j] -= M[j - 2]
    return M


class RuntimeMesh(eqx.Module):
    r"""The generalised mesh force of a :class:`GearMesh` in run-time form (module docstring).

    Build with :meth:`from_mesh` (inside the solve's set-up, so the fit is differentiable in
    the geometry). **Fields:** `mesh` (the element: stiffness, `eps`, `c_m`, `b0`), `e_d`
    (12,), `P` (J, 3, 14): the fitted series of $[V, n_c, b_g]$ and of their first and second
    derivatives in $x = \Delta a/\Delta a_{max}$ as polynomial coefficients (converted from the
    Chebyshev fit; J = 6 keeps the conversion well conditioned; evaluated by Horner's rule), `da_max` (m: the half-range of the fit; beyond it the series
    extrapolates), and the TE and runout harmonics as amplitude / angular frequency / phase
    arrays `te` (3, H + 2) and `runout` (3, 2).
    """

    mesh: GearMesh
    e_d: Float[Array, " 12"]
    P: Float[Array, "Jg 3 14"]
    da_max: Float[Array, ""]
    te: Float[Array, "3 H"]
    runout: Float[Array, "3 2"]
    k_table: Float[Array, "2 Js N"] | None = None

    @classmethod
    def from_mesh(cls, mesh: GearMesh, da_max: ArrayLike, n_cheb: int = 6) -> RuntimeMesh:
        """Fit the Δa-dependent geometry of `mesh` on |Δa| ≤ `da_max` (m) with `n_cheb` terms."""
        if not (isinstance(n_cheb, int) and n_cheb >= 3):
            raise ValueError(f"RuntimeMesh.from_mesh: n_cheb={n_cheb!r} must be an integer >= 3")
        da_max = jnp.asarray(da_max, dtype=float)
        if not isinstance(da_max, jax.core.Tracer) and not float(da_max) > 0:
            raise ValueError(f"RuntimeMesh.from_mesh: da_max={float(da_max)!r} m must be > 0")
        nodes = _cheb_nodes(n_cheb)
        # coefficients c = A f(nodes): discrete Chebyshev transform
        A = (2.0 / n_cheb) * _cheb_matrix(nodes, n_cheb).T
        A[0] *= 0.5
        A = jnp.asarray(A)
        das = da_max * jnp.asarray(nodes)
        e_c = mesh.e_c
        Vs = jax.vmap(mesh.projection)(das)  # (J, 12)
        Ns = Vs[:, 0:3] @ e_c
        Bs = 0.5 * jax.vmap(lambda d: backlash_change(mesh.geometry, d))(das)
        z3 = jnp.zeros(3)
        e_d = jnp.concatenate([-e_c, z3, e_c, z3])
        C = A @ jnp.concatenate([Vs, Ns[:, None], Bs[:, None]], axis=1)  # Chebyshev (J, 14)
        P0 = jnp.asarray(_cheb_to_monomial(n_cheb).T) @ C  # monomial coefficients (J, 14)
        i = jnp.arange(n_cheb, dtype=float)[:, None]
        P1 = jnp.concatenate([(i * P0)[1:], jnp.zeros((1, 14))])  # of d/dx
        P2 = jnp.concatenate([(i * (i - 1.0) * P0)[2:], jnp.zeros((2, 14))])  # of d²/dx²
        P = jnp.stack([P0, P1, P2], axis=1)  # (J, 3, 14)
        te, bl = mesh.error, mesh.backlash
        w1, w2 = 2.0 * jnp.pi * mesh.f1, 2.0 * jnp.pi * mesh.f2
        k = jnp.arange(1, te.amplitudes.shape[0] + 1, dtype=float)
        te_arr = jnp.stack([
            jnp.concatenate([te.amplitudes, jnp.stack([te.runout1, te.runout2])]),
            jnp.concatenate([2.0 * jnp.pi * mesh.f_m * k, jnp.stack([w1, w2])]),
            jnp.concatenate([te.phases, jnp.stack([te.runout1_phase, te.runout2_phase])]),
        ])
        runout = jnp.stack([jnp.stack([bl.runout1, bl.runout2]), jnp.stack([w1, w2]),
                            jnp.stack([bl.runout1_phase, bl.runout2_phase])])
        # a separable stiffness model (FourierMeshStiffness) gives the phase series of each
        # term and its phase derivative tabulated on N points per mesh period, for cubic
        # Hermite interpolation (error ~ (2πh/N)⁴/384 of harmonic h: < 1e-10 of the mean
        # stiffness here; tested): one evaluation costs a gather instead of cos/sin of every
        # harmonic. Other models return None and are called as they are.
        k_table = mesh.stiffness.phase_table(_K_TABLE_POINTS)
        return cls(mesh=mesh, e_d=e_d, P=P, da_max=da_max, te=te_arr, runout=runout,
                   k_table=k_table)

    def generalized_force(
        self,
        t: ArrayLike,
        q: Float[ArrayLike, " 12"],
        qdot: Float[ArrayLike, " 12"],
        ramp: ArrayLike = 1.0,
    ) -> Float[Array, " 12"]:
        """$Q = -F_n V$ on the 12 mesh DOFs, as `GearMesh.force(t, q, qdot, ramp).generalized_force`."""
        t = jax.lax.stop_gradient(jnp.asarray(t, dtype=float))
        ramp = jax.lax.stop_gradient(jnp.asarray(ramp, dtype=float))
        return _force(self, t, jnp.asarray(q, dtype=float), jnp.asarray(qdot, dtype=float), ramp)


def _geometry(rt: RuntimeMesh, da):
    """V, V', V'' (12,) and (n_c, n_c', n_c''), (b_g, b_g', b_g'') at offset `da`."""
    s = 1.0 / rt.da_max
    x = da * s
    G = rt.P[-1]
    for j in range(rt.P.shape[0] - 2, -1, -1):  # Horner (one fused elementwise chain)
        G = G * x + rt.P[j]
    G = G * jnp.stack([1.0, s, s * s])[:, None]  # (3, 14): values, d/dΔa, d²/dΔa²
    return G[0, :12], G[1, :12], G[2, :12], (G[0, 12], G[1, 12], G[2, 12]), (
        G[0, 13], G[1, 13], G[2, 13])


def _cos_and_rate(arr, t):
    """Σ a cos(ω t + φ) and its time derivative for arr = [a; ω; φ]."""
    arg = arr[1] * t + arr[2]
    return jnp.sum(arr[0] * jnp.cos(arg)), -jnp.sum(arr[0] * arr[1] * jnp.sin(arg))


def _module_stiffness(rt, phase, da):
    return rt.mesh.mesh_stiffness(phase, da), rt.mesh.mean_stiffness(da)


def _tabulated_stiffness(rt, phase, da):
    """k_m(φ, Δa) and its phase mean from `k_table` (cubic Hermite in φ; the stiffness model's
    `phase_table` and `phase_weights`)."""
    st = rt.mesh.stiffness
    n = rt.k_table.shape[-1]
    u = (phase - jnp.floor(phase)) * n
    i0 = jnp.floor(u)
    tau = u - i0
    i0 = i0.astype(int) % n
    i1 = (i0 + 1) % n
    a0, a1 = rt.k_table[:, :, i0], rt.k_table[:, :, i1]  # (2, J): value, d/dφ
    t2, t3 = tau * tau, tau * tau * tau
    h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1.0, t3 - 2 * t2 + tau, 3 * t2 - 2 * t3, t3 - t2
    gi = h00 * a0[0] + h01 * a1[0] + (h10 * a0[1] + h11 * a1[1]) / n
    T = st.phase_weights(da)
    scale = rt.mesh.stiffness_scale
    return (T @ gi) * scale, st.mean(da) * scale


def evaluate_mesh(rt: RuntimeMesh, t, q, qd, ramp, partials: bool):
    gm = rt.mesh
    e_d = rt.e_d
    Q2 = jnp.stack([q, qd], axis=1)  # (12, 2)
    da, dad = e_d @ Q2
    V, Vp, Vpp, (nc, ncp, ncpp), (bg, bgp, bgpp) = _geometry(rt, da)
    (Vq, Vqd), (Vpq, Vpqd), (Vppq, _) = jnp.stack([V, Vp, Vpp]) @ Q2
    E, Ed = _cos_and_rate(rt.te, t)
    R, Rd = _cos_and_rate(rt.runout, t)
    cw = Vpq + nc + da * ncp
    w = V + cw * e_d  # ∂x/∂q
    x = Vq + da * nc - ramp * E
    xdot = Vqd + cw * dad - ramp * Ed
    b = gm.backlash.b0 + ramp * R + bg
    bdot = ramp * Rd + bgp * dad
    eps = gm.eps
    u1, u2 = (x - b) / eps, (-x - b) / eps
    s1, s2 = jax.nn.sigmoid(u1), jax.nn.sigmoid(u2)
    D = eps * (jax.nn.softplus(u1) - jax.nn.softplus(u2))
    G, Db = s1 + s2, s2 - s1
    phase = gm.mesh_phase(t)
    stiff = _tabulated_stiffness if rt.k_table is not None else _module_stiffness
    if partials:
        (k, km), (k_da, km_da) = jax.jvp(lambda d: stiff(rt, phase, d), (da,),
                                         (jnp.ones_like(da),))
    else:
        k, km = stiff(rt, phase, da)
    keff = ramp * k + (1.0 - ramp) * km
    Ddot = G * xdot + Db * bdot
    c_m = gm.damping
    F = keff * D + c_m * Ddot
    g = -F * V
    if not partials:
        return g
    keff_da = ramp * k_da + (1.0 - ramp) * km_da
    p1, p2 = s1 * (1.0 - s1) / eps, s2 * (1.0 - s2) / eps  # σ'(u)/ε
    G_x, G_b = p1 - p2, -p1 - p2
    Db_x, Db_b = -p1 - p2, p1 - p2
    dD = G * w + (Db * bgp) * e_d  # ∂D/∂q (= ∂Δ̇/∂q̇ / 1)
    dxdot_q = Vpqd * e_d + dad * Vp + dad * (Vppq + 2.0 * ncp + da * ncpp) * e_d
    dDdot_q = ((G_x * xdot + Db_x * bdot) * w + ((G_b * xdot + Db_b * bdot) * bgp) * e_d
               + G * dxdot_q + (Db * bgpp * dad) * e_d)
    F_q = (keff_da * D) * e_d + keff * dD + c_m * dDdot_q
    F_qd = c_m * dD
    return g, (V, Vp, F, F_q, F_qd)


@eqx.filter_custom_jvp
def _force(rt, t, q, qd, ramp):
    return evaluate_mesh(rt, t, q, qd, ramp, partials=False)


@_force.def_jvp
def _force_jvp(primals, tangents):
    rt, t, q, qd, ramp = primals
    d_rt, _, dq, dqd, _ = tangents  # t and ramp are stop_gradient'ed by the caller
    g, (V, Vp, F, F_q, F_qd) = evaluate_mesh(rt, t, q, qd, ramp, partials=True)
    dg = jnp.zeros_like(g)
    if dq is not None:
        dg = dg - V * (F_q @ dq) - (F * (rt.e_d @ dq)) * Vp
    if dqd is not None:
        dg = dg - V * (F_qd @ dqd)
    if d_rt is not None and any(leaf is not None for leaf in jax.tree_util.tree_leaves(
            d_rt, is_leaf=lambda x: x is None)):
        # parameter tangents (sensitivities w.r.t. mesh parameters): plain forward mode
        rt_dyn, rt_static = eqx.partition(rt, eqx.is_inexact_array)
        d_dyn = jax.tree_util.tree_map(
            lambda p, d: None if p is None else (jnp.zeros_like(p) if d is None else d),
            rt_dyn, d_rt, is_leaf=lambda x: x is None)

        def of_params(dyn):
            return evaluate_mesh(eqx.combine(dyn, rt_static), t, q, qd, ramp, partials=False)

        dg = dg + jax.jvp(of_params, (rt_dyn,), (d_dyn,))[1]
    return g, dg

