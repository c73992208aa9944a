r"""A plain NumPy/SciPy implementation of jaxgear's equations, for the benchmarks.

The matrices are exported once from a built :class:`jaxgear.Gearbox` to NumPy; everything
that runs per right-hand-side call (the mesh force with its time-varying stiffness, TE,
backlash and smoothed dead zone, the inertial loads of the maneuver) is **pure NumPy**
(plus `scipy.special.expit`), and the time integration is `scipy.integrate.solve_ivp`.
No JAX function is called while integrating.

**The equations** (docs/equations.md, formulated as `jaxgear.solve` does): with the static
equilibrium $q_s$ (taken from :func:`jaxgear.static_equilibrium`) and the fixed Ritz basis
$Φ$ of the model (`model.basis`, mass-normalised modes with the mean mesh stiffness),
$q = q_s + Φη$ and

$$Φ^TMΦ\,\ddot η + (Φ^TCΦ + 2ζ\,\mathrm{diag}\,ω)\,\dot η + Φ^TKΦ\,η
   = Φ^T\big(F_{torque} + F_{base}(q, \dot q) + F_{mesh}(t, q, \dot q) - K q_s\big),$$

$F_{base} = -L[a_{eff}; \dot Ω] - M P\,(Ω×Ω×x_o + (\dot Ω× + Ω×Ω×)u + 2Ω×\dot u) + G_{rot}Ω$
(`jaxgear.gearbox.base_loads`). The maneuvers benchmarked have constant $a_{eff}, Ω, \dot Ω$
(level flight, a centrifuge arm at constant speed), for which these loads are affine in
$(q, \dot q)$: they are exported once as a constant load and two matrices (from jaxgear's
`base_loads`, like M, K, C; for level flight just $-L[a_{eff}; 0]$), folded into the linear
part, and the right-hand side is one dense first-order matvec plus the rank-one mesh force
on the 12 mesh DOFs. The state is scaled as in `jaxgear.solve`
($η/10^{-6}$, $\dot η/(10^{-6}\,2πf_m)$) so that `rtol`/`atol` mean the same for both codes.

:class:`FullSystem` is the same model without the basis (all condensed DOFs, modal damping
$2ζω_i$ on *every* undamped mode of the linear system, as the basis gives for the retained
ones); it is stiff (highest condensed modes ≫ f_m) and needs an implicit method.

**Mesh force** (docs/gear-mesh.md, `jaxgear.gear.mesh.GearMesh.force`), reimplemented
line by line in NumPy: $Δa = (u_2 - u_1)\cdot e_c$, $α_{wt}(a_w + Δa)$, the projection vector
$V(Δa)$, $δ = V^Tq$, gap coordinate $x = δ + Δa\,(n\cdot e_c) - e(t)$, half gap
$b = b_0 + \text{runout} + \tfrac12Δj_{bn}(Δa)$, $Δ_m = D_ε(x; b)$ (softplus dead zone),
$\dot Δ_m = g_ε\dot x + ∂_bD_ε\,\dot b$ with the *analytic* total time derivatives
$\dot x, \dot b$ (jaxgear obtains them by forward-mode AD), $F_n = k_mΔ_m + c_m\dot Δ_m$,
$Q = -F_nV$. The mesh stiffness $k_m(φ, Δa)$ of the sliced potential-energy model
is evaluated in NumPy exactly as the model's own stiffness object does: for the run-time
`FourierMeshStiffness` (the Chebyshev-in-Δa × Fourier-in-φ series that jaxgear fits at build
time to the sliced model) the same series with the same coefficients; for a
`SlicedMeshStiffness` the same tabulated cubic-spline tooth compliances, contact kinematics
and logistic gates per slice and pair; for `HarmonicMeshStiffness` its harmonics.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.special import expit

__all__ = [
    "FullSystem",
    "NumpyMesh",
    "ReducedSystem",
    "ScipyResult",
    "export_full",
    "export_reduced",
    "simulate_scipy",
]

_Q_SCALE = 1e-6  # same state scaling as jaxgear.solve


def _np(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


# --------------------------------------------------------------------------------------------
# mesh force in NumPy
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class NumpyMesh:
    """The gear mesh element's parameters as NumPy values, and its force (pure NumPy).

    Built from a `jaxgear.gear.mesh.GearMesh` by :meth:`from_jax`. SI units throughout;
    conventions (flank normal, δ > 0 in compression, $Q = -F_nV$) as in
    `jaxgear.gear.mesh`.
    """

    a: float
    alpha_t: float
    a_w: float
    rb1: float
    rb2: float
    ra1: float
    ra2: float
    beta_b: float
    p_bt: float
    face_width: float
    gamma: float
    flank: float
    f_m: float
    f1: float
    f2: float
    eps: float
    c_m: float
    te_amp: np.ndarray
    te_phase: np.ndarray
    te_run: np.ndarray  # (2,) runout amplitudes of e, m
    te_run_phase: np.ndarray
    b0: float
    b_run: np.ndarray  # (2,) half-gap runout amplitudes, m
    b_run_phase: np.ndarray
    stiffness: dict

    @classmethod
    def from_jax(cls, mesh) -> NumpyMesh:
        """Export a `jaxgear.gear.mesh.GearMesh` (``model.mesh.mesh``) to NumPy."""
        from jaxgear.gear.mesh import HarmonicMeshStiffness
        from jaxgear.gear.stiffness import SlicedMeshStiffness, hertz_compliance

        g = mesh.geometry
        st = mesh.stiffness
        sc = float(mesh.stiffness_scale)  # E / E_ref of the element: stiffness ∝ E
        if isinstance(st, SlicedMeshStiffness):
            stiff = {
                "kind": "sliced",
                "c_h": float(hertz_compliance(st.E1, st.nu1, st.E2, st.nu2)) / sc,
                "w": float(st.smoothing),
                # c_i(ρ) = S_E(ρ)/E + S_G(ρ)/G: both splines share the grid, so their
                # coefficients combine into one table per gear (same values, half the work)
                "coef1": (_np(st.coef_E1) / float(st.E1)
                          + _np(st.coef_G1) / (float(st.E1) / (2.0 * (1.0 + float(st.nu1))))) / sc,
                "coef2": (_np(st.coef_E2) / float(st.E2)
                          + _np(st.coef_G2) / (float(st.E2) / (2.0 * (1.0 + float(st.nu2))))) / sc,
                "rho0_1": float(st.rho0_1), "drho1": float(st.drho1),
                "rho0_2": float(st.rho0_2), "drho2": float(st.drho2),
                "s_window": float(st.s_window), "slice_pos": _np(st.slice_pos),
                "n_pairs": int(st.n_pairs),
            }
        elif type(st).__name__ == "FourierMeshStiffness":
            # jaxgear.gear.stiffness.FourierMeshStiffness: Chebyshev in Δa × Fourier in φ
            stiff = {"kind": "fourier", "c0": _np(st.c0) * sc, "a": _np(st.a) * sc,
                     "b": _np(st.b) * sc, "da_max": float(st.da_max)}
        elif isinstance(st, HarmonicMeshStiffness):
            stiff = {"kind": "harmonic", "k_mean": float(st.k_mean) * sc,
                     "amp": _np(st.amplitudes) * sc, "phase": _np(st.phases)}
        else:
            raise ValueError(
                f"scipy_baseline: mesh stiffness {type(st).__name__} has no NumPy version "
                "(supported: SlicedMeshStiffness, FourierMeshStiffness, HarmonicMeshStiffness)"
            )
        e, bl = mesh.error, mesh.backlash
        return cls(
            a=float(g.a), alpha_t=float(g.alpha_t), a_w=float(g.a_w), rb1=float(g.rb1),
            rb2=float(g.rb2), ra1=float(g.ra1), ra2=float(g.ra2), beta_b=float(g.beta_b),
            p_bt=float(g.p_bt), face_width=float(g.b), gamma=float(mesh.gamma),
            flank=float(mesh.flank), f_m=float(mesh.f_m), f1=float(mesh.f1), f2=float(mesh.f2),
            eps=float(mesh.eps), c_m=float(mesh.damping),
            te_amp=_np(e.amplitudes), te_phase=_np(e.phases),
            te_run=_np([e.runout1, e.runout2]), te_run_phase=_np([e.runout1_phase, e.runout2_phase]),
            b0=float(bl.b0), b_run=_np([bl.runout1, bl.runout2]),
            b_run_phase=_np([bl.runout1_phase, bl.runout2_phase]), stiffness=stiff,
        )

    # ---- pieces ----

    @property
    def e_c(self) -> np.ndarray:
        return np.array([math.cos(self.gamma), math.sin(self.gamma), 0.0])

    def _alpha(self, da: float) -> tuple[float, float]:
        """α_wt(a_w + Δa) and dα_wt/dΔa (cos α_wt = a cos α_t / a_w)."""
        aw = self.a_w + da
        c = self.a * math.cos(self.alpha_t) / aw
        if abs(c) > 1.0:
            raise FloatingPointError("operating centre distance smaller than rb1 + rb2")
        alpha = math.acos(c)
        return alpha, c / (aw * math.sin(alpha))

    def _normal(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Flank normal n(α_wt) and dn/dα_wt (`jaxgear.gear.mesh.flank_normal`)."""
        s = self.flank
        ca, sa = math.cos(alpha), math.sin(alpha)
        cg, sg = math.cos(self.gamma), math.sin(self.gamma)
        cb, sb = math.cos(self.beta_b), math.sin(self.beta_b)
        n = np.array([cb * (sa * cg - s * ca * sg), cb * (sa * sg + s * ca * cg), -s * sb])
        dn = np.array([cb * (ca * cg + s * sa * sg), cb * (ca * sg - s * sa * cg), 0.0])
        return n, dn

    def projection(self, da: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """V(Δa) (12,), dV/dα_wt (12,), α_wt and dα_wt/dΔa (`line_of_action`)."""
        alpha, dalpha = self._alpha(da)
        n, dn = self._normal(alpha)
        ec = self.e_c
        ca, sa = math.cos(alpha), math.sin(alpha)
        rho1, rho2 = (self.rb1 / ca) * ec, -(self.rb2 / ca) * ec
        drho1, drho2 = (self.rb1 * sa / ca**2) * ec, -(self.rb2 * sa / ca**2) * ec
        V = np.concatenate([n, _cross(rho1, n), -n, -_cross(rho2, n)])
        dV = np.concatenate([dn, _cross(drho1, n) + _cross(rho1, dn), -dn,
                             -(_cross(drho2, n) + _cross(rho2, dn))])
        return V, dV, alpha, dalpha

    def transmission_error(self, t: float) -> tuple[float, float]:
        """e(t) and ė(t), m and m/s (`HarmonicError`)."""
        k = np.arange(1, self.te_amp.shape[0] + 1)
        w = 2.0 * math.pi * k * self.f_m
        arg = w * t + self.te_phase
        fr = 2.0 * math.pi * np.array([self.f1, self.f2])
        argr = fr * t + self.te_run_phase
        e = float(np.sum(self.te_amp * np.cos(arg)) + np.sum(self.te_run * np.cos(argr)))
        ed = float(-np.sum(self.te_amp * w * np.sin(arg)) - np.sum(self.te_run * fr * np.sin(argr)))
        return e, ed

    def stiffness_mean(self, da: float, alpha: float) -> float:
        """Phase-averaged mesh stiffness k̄_m(Δa), N/m (the model's `mean`)."""
        st = self.stiffness
        if st["kind"] == "fourier":
            return float(self._cheb(da, st) @ st["c0"])
        if st["kind"] == "harmonic":
            return st["k_mean"]
        # SlicedMeshStiffness.mean: rectangle rule on 256 phases
        return float(np.mean([self.stiffness_at(p, da, alpha) for p in np.arange(256) / 256]))

    @staticmethod
    def _cheb(da: float, st: dict) -> np.ndarray:
        x = da / st["da_max"]
        J = st["c0"].shape[0]
        T = [1.0, x]
        for _ in range(2, J):
            T.append(2.0 * x * T[-1] - T[-2])
        return np.array(T[:J])

    def stiffness_at(self, phase: float, da: float, alpha: float) -> float:
        """Mesh stiffness k_m(φ, Δa), N/m (the model's `__call__` in NumPy)."""
        st = self.stiffness
        if st["kind"] == "fourier":
            T = self._cheb(da, st)
            ang = 2.0 * math.pi * np.arange(1, st["a"].shape[1] + 1) * phase
            return float(T @ (st["c0"] + st["a"] @ np.cos(ang) + st["b"] @ np.sin(ang)))
        if st["kind"] == "harmonic":
            j = np.arange(1, st["amp"].shape[0] + 1)
            return st["k_mean"] + float(np.sum(st["amp"] * np.cos(2 * math.pi * j * phase + st["phase"])))
        aw = self.a_w + da
        rs = self.rb1 + self.rb2
        L = math.sqrt(aw * aw - rs * rs)
        s_E = math.sqrt(self.ra1**2 - self.rb1**2)
        s_A = L - math.sqrt(self.ra2**2 - self.rb2**2)
        alpha0 = math.acos(self.a * math.cos(self.alpha_t) / self.a_w)
        s_ref = self.rb1 * (math.tan(alpha0) + alpha - alpha0) + phase * self.p_bt
        s_slice = s_ref + math.tan(abs(self.beta_b)) * self.face_width * st["slice_pos"]
        qq = (s_slice - st["s_window"]) / self.p_bt
        qq = qq - np.floor(qq)
        s = st["s_window"] + (qq[None, :] + np.arange(st["n_pairs"])[:, None]) * self.p_bt
        w = st["w"]
        gate = expit((s - s_A) / w) * expit((s_E - s) / w)
        c1 = _spline(st["coef1"], st["rho0_1"], st["drho1"], s)
        c2 = _spline(st["coef2"], st["rho0_2"], st["drho2"], L - s)
        db = self.face_width / st["slice_pos"].shape[0]
        return float(np.sum(gate * db / (c1 + c2 + st["c_h"])))

    # ---- the force ----

    def force(
        self, t: float, q: np.ndarray, qd: np.ndarray, ramp: float = 1.0
    ) -> tuple[np.ndarray, float, float]:
        r"""Generalised mesh force on the 12 mesh DOFs (docs/gear-mesh.md), pure NumPy.

        **Arguments:**

        - `t`: time, s.
        - `q`, `qd`: the 12 mesh-node DOFs (pinion then wheel; m, rad) and their rates.
        - `ramp`: start-up factor in [0, 1] on the time-varying parts (stiffness fluctuation
          about its mean, TE, runouts), as `GearMesh.force`; like there it is held constant
          in the time derivatives $\dot x$, $\dot b$.

        **Returns:** `(Q, F_n, δ)`: $Q = -F_nV$ (N, N·m), shape `(12,)`; the normal force
        $F_n$, N; the dynamic TE $δ = V^Tq$, m.
        """
        ec = self.e_c
        da = float(np.dot(q[6:9] - q[0:3], ec))
        dda = float(np.dot(qd[6:9] - qd[0:3], ec))
        V, dV, alpha, dalpha = self.projection(da)
        delta = float(V @ q)
        nec = float(V[0:3] @ ec)
        dnec = float(dV[0:3] @ ec)
        # gap coordinate x = δ + Δa (n·e_c) − e and its total time derivative
        e, ed = self.transmission_error(t)
        e, ed = ramp * e, ramp * ed
        x = delta + da * nec - e
        xd = float(V @ qd) + (float(dV @ q) + da * dnec) * dalpha * dda + dda * nec - ed
        # half gap b = b0 + runout + ½ Δj_bn(Δa), Δj_bn = 2 (rb1 + rb2) cos β_b Δinv α_wt
        fr = 2.0 * math.pi * np.array([self.f1, self.f2])
        argr = fr * t + self.b_run_phase
        alpha0 = math.acos(self.a * math.cos(self.alpha_t) / self.a_w)
        inv = (math.tan(alpha) - alpha) - (math.tan(alpha0) - alpha0)
        k_b = (self.rb1 + self.rb2) * math.cos(self.beta_b)
        b = self.b0 + ramp * float(np.sum(self.b_run * np.cos(argr))) + k_b * inv
        bd = -ramp * float(np.sum(self.b_run * fr * np.sin(argr))) + k_b * math.tan(alpha) ** 2 * dalpha * dda
        # smoothed dead zone, contact gate, ∂D/∂b
        eps = self.eps
        zp, zm = (x - b) / eps, (-x - b) / eps
        dm = eps * (np.logaddexp(0.0, zp) - np.logaddexp(0.0, zm))
        sp, sm = expit(zp), expit(zm)
        dm_dot = (sp + sm) * xd + (sm - sp) * bd
        k_m = self.stiffness_at(self.f_m * t, da, alpha)
        if ramp != 1.0:
            k_bar = self.stiffness_mean(da, alpha)
            k_m = k_bar + ramp * (k_m - k_bar)
        F_n = k_m * dm + self.c_m * dm_dot
        return -F_n * V, F_n, delta


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    # np.cross is slow for single 3-vectors (axis handling dominates)
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]])


def _spline(coef: np.ndarray, x0: float, dx: float, x: np.ndarray) -> np.ndarray:
    # piecewise cubic on a uniform grid, clamped (jaxgear.gear.stiffness._spline_eval)
    n = coef.shape[0]
    xc = np.clip(x, x0, x0 + n * dx)
    i = np.clip(np.floor((xc - x0) / dx).astype(int), 0, n - 1)
    t = xc - (x0 + i * dx)
    c = coef[i]
    return ((c[..., 0] * t + c[..., 1]) * t + c[..., 2]) * t + c[..., 3]


# --------------------------------------------------------------------------------------------
# exported linear systems
# --------------------------------------------------------------------------------------------


def _maneuver_constants(maneuver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vals = []
    for t in (0.0, 0.0123):
        vals.append([_np(maneuver.a_eff(t)), _np(maneuver.omega(t)), _np(maneuver.omega_dot(t))])
    for (x0, x1), name in zip(zip(*vals), ("a_eff", "omega", "omega_dot")):
        if not np.allclose(x0, x1, rtol=0, atol=0):
            raise ValueError(
                f"scipy_baseline: maneuver {type(maneuver).__name__} has a time-varying {name} "
                f"({x0.tolist()} at t=0, {x1.tolist()} at t=0.0123 s); only constant maneuvers "
                "are supported"
            )
    return tuple(vals[0])


def _model_parts(model, maneuver, q_s=None):
    r"""NumPy M, K, C, q_s and the base-load operators of `model` under a constant `maneuver`.

    For a maneuver with constant $a_{eff}, Ω, \dot Ω$ the non-inertial loads of
    `jaxgear.gearbox.base_loads` (docs/maneuvers.md) are affine in $(q, \dot q)$:
    $F_{base} = F_b + B_q q + B_{\dot q}\dot q$ (translational/Euler/centripetal constant
    load and gyroscopic moments of the base rotation; centripetal/Euler stiffness; Coriolis).
    They are exported once, like M, K and C, as these matrices (evaluated from jaxgear's own
    `base_loads` at build time, so both codes use the same definition); affinity is checked.
    """
    import jax
    import jax.numpy as jnp

    import jaxgear as jg
    from jaxgear.gearbox import base_loads

    _maneuver_constants(maneuver)
    M = _np(model.mass_matrix())
    K = _np(model.stiffness_matrix())
    C = _np(model.damping_matrix())
    T = _np(model.torque_vector())
    q_s = _np(jg.static_equilibrium(model, maneuver) if q_s is None else q_s)
    n = model.n_dof
    zeros = jnp.zeros(n)
    t0 = jnp.asarray(0.0)

    def f(q, qd):
        return base_loads(model, maneuver, t0, q, qd)

    Fb = _np(f(zeros, zeros))
    Bq = _np(jax.jacfwd(lambda q: f(q, zeros))(zeros))
    Bqd = _np(jax.jacfwd(lambda qd: f(zeros, qd))(zeros))
    rng = np.random.default_rng(0)
    q1, qd1 = rng.normal(size=n) * 1e-5, rng.normal(size=n) * 1e-2
    F1 = _np(f(jnp.asarray(q1), jnp.asarray(qd1)))
    lin = Fb + Bq @ q1 + Bqd @ qd1
    if not np.allclose(F1, lin, rtol=1e-10, atol=1e-10 * max(np.max(np.abs(F1)), 1.0)):
        raise ValueError(
            "scipy_baseline: jaxgear.gearbox.base_loads is not affine in (q, qdot) for "
            f"{type(maneuver).__name__}: max deviation {np.max(np.abs(F1 - lin)):.3e}"
        )
    return {"M": M, "K": K, "C": C, "F0": T + Fb, "Ku": -Bq, "Cu": -Bqd, "q_s": q_s}


def _bearing_data(model):
    return [(_np(b.k), _np(b.c), np.asarray(b.shaft_dofs), np.asarray(b.casing_dofs))
            for b in model.bearings]


@dataclasses.dataclass
class ReducedSystem:
    r"""The reduced first-order system $\dot y = A y + f_0 + B\,Q_{mesh}(t, q_{12}, \dot q_{12})$.

    `y = [η/s_q, η̇/(s_q ω_r)]` (s_q = 1e-6, ω_r = 2π f_m), η the Ritz coordinates.
    """

    A: np.ndarray  # (2m, 2m)
    f0: np.ndarray  # (2m,)
    B: np.ndarray  # (2m, 12)
    Phi: np.ndarray  # (n, m)
    Phi_mesh: np.ndarray  # (12, m)
    q_s: np.ndarray  # (n,)
    mesh: NumpyMesh
    bearings: list
    w_ref: float
    n_dof: int
    mesh_dofs: np.ndarray  # (12,) global DOFs of the two mesh nodes

    @property
    def n_modes(self) -> int:
        return self.Phi.shape[1]

    def unpack(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global q, q̇ (n, ...) from scaled states y (2m, ...)."""
        m = self.n_modes
        eta = y[:m] * _Q_SCALE
        etad = y[m:] * (_Q_SCALE * self.w_ref)
        return self.q_s[:, None] + self.Phi @ eta, self.Phi @ etad

    def rhs(self, t: float, y: np.ndarray, ramp: float = 1.0) -> np.ndarray:
        m = self.n_modes
        eta = y[:m] * _Q_SCALE
        etad = y[m:] * (_Q_SCALE * self.w_ref)
        q12 = self.mesh_qs + self.Phi_mesh @ eta
        qd12 = self.Phi_mesh @ etad
        Q, _, _ = self.mesh.force(t, q12, qd12, ramp)
        return self.A @ y + self.f0 + self.B @ Q

    def __post_init__(self):
        self.mesh_qs = self.q_s[self.mesh_dofs]


@dataclasses.dataclass
class FullSystem:
    r"""All condensed DOFs, no basis: $\dot y = A y + f_0 + B\,Q_{mesh}$ with $y = [x/s_q, \dot x/(s_qω_r)]$,
    $q = q_s + x$. Modal damping $2ζω_i$ on every undamped mode (`C_modal = MΦ_all diag(2ζω)Φ_allᵀM`).
    `jac` is the linear part plus the mean, in-contact mesh stiffness (an approximate Jacobian
    for implicit methods)."""

    A: np.ndarray
    f0: np.ndarray
    B: np.ndarray
    q_s: np.ndarray
    mesh: NumpyMesh
    bearings: list
    w_ref: float
    n_dof: int
    mesh_dofs: np.ndarray
    jac: np.ndarray

    def unpack(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n_dof
        return self.q_s[:, None] + y[:n] * _Q_SCALE, y[n:] * (_Q_SCALE * self.w_ref)

    def rhs(self, t: float, y: np.ndarray, ramp: float = 1.0) -> np.ndarray:
        n = self.n_dof
        md = self.mesh_dofs
        q12 = self.q_s[md] + y[:n][md] * _Q_SCALE
        qd12 = y[n:][md] * (_Q_SCALE * self.w_ref)
        Q, _, _ = self.mesh.force(t, q12, qd12, ramp)
        return self.A @ y + self.f0 + self.B @ Q


def _first_order(Minv, Keff, Ceff, F, S, w_ref):
    """Scaled first-order matrices for ẍ = Minv (F − Keff x − Ceff ẋ + S Q)."""
    m = Keff.shape[0]
    s, sv = _Q_SCALE, _Q_SCALE * w_ref
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m) * w_ref  # d(x/s)/dt = ẋ/s = w_ref · (ẋ/sv)
    A[m:, :m] = -(Minv @ Keff) * (s / sv)
    A[m:, m:] = -(Minv @ Ceff)
    f0 = np.concatenate([np.zeros(m), (Minv @ F) / sv])
    B = np.concatenate([np.zeros((m, S.shape[1])), (Minv @ S) / sv], axis=0)
    return A, f0, B


def export_reduced(model, maneuver, *, q_s=None) -> ReducedSystem:
    """Export the reduced equations of `jaxgear.solve` for `model` under a constant `maneuver`.

    **Arguments:**

    - `model`: a built `jaxgear.Gearbox`.
    - `maneuver`: `jg.LevelFlight` (no time profile) or `jg.RotatingBase`.
    - `q_s`: the static equilibrium, shape `(n,)`; default `jg.static_equilibrium(model,
      maneuver)` (jaxgear's Newton solve, the same as `simulate` starts from).

    **Returns:** a :class:`ReducedSystem` (NumPy).
    """
    p = _model_parts(model, maneuver, q_s)
    Phi = _np(model.basis)
    omega = _np(model.basis_omega)
    zeta = float(model.modal_damping_ratio)
    M, K, C = p["M"], p["K"], p["C"]
    md = np.asarray(model.mesh_dofs)
    Mr = Phi.T @ M @ Phi
    Keff = Phi.T @ (K + p["Ku"]) @ Phi
    Ceff = Phi.T @ (C + p["Cu"]) @ Phi + 2.0 * zeta * np.diag(omega)
    # load at η = 0: F0 − K q_s − Ku q_s (the static-equilibrium offset)
    F = Phi.T @ (p["F0"] - (K + p["Ku"]) @ p["q_s"])
    w_ref = 2.0 * math.pi * float(model.f_mesh)
    A, f0, B = _first_order(np.linalg.inv(Mr), Keff, Ceff, F, Phi[md, :].T, w_ref)
    sys = ReducedSystem(A=A, f0=f0, B=B, Phi=Phi, Phi_mesh=Phi[md, :], q_s=p["q_s"],
                        mesh=NumpyMesh.from_jax(model.mesh.mesh), bearings=_bearing_data(model),
                        w_ref=w_ref, n_dof=model.n_dof, mesh_dofs=md)
    return sys


def export_full(model, maneuver, *, q_s=None) -> FullSystem:
    """Export the full condensed-DOF equations (no Ritz basis) of `model` (see :class:`FullSystem`).

    Arguments as :func:`export_reduced`.
    """
    import scipy.linalg

    p = _model_parts(model, maneuver, q_s)
    M, K, C = p["M"], p["K"], p["C"]
    md = np.asarray(model.mesh_dofs)
    zeta = float(model.modal_damping_ratio)
    Km = np.zeros_like(K)
    Km[np.ix_(md, md)] = _np(model.mesh.mesh.linearised_stiffness(0.0))
    Ms = 0.5 * (M + M.T)
    lam, Phi_all = scipy.linalg.eigh(0.5 * (K + Km + (K + Km).T), Ms)
    w_all = np.sqrt(np.maximum(lam, 0.0))
    C_modal = Ms @ Phi_all @ np.diag(2.0 * zeta * w_all) @ Phi_all.T @ Ms
    Keff = K + p["Ku"]
    Ceff = C + p["Cu"] + C_modal
    F = p["F0"] - Keff @ p["q_s"]
    n = model.n_dof
    S = np.zeros((n, 12))
    S[md, np.arange(12)] = 1.0
    w_ref = 2.0 * math.pi * float(model.f_mesh)
    Minv = np.linalg.inv(M)
    A, f0, B = _first_order(Minv, Keff, Ceff, F, S, w_ref)
    jac, _, _ = _first_order(Minv, Keff + Km, Ceff, F, S, w_ref)
    return FullSystem(A=A, f0=f0, B=B, q_s=p["q_s"], mesh=NumpyMesh.from_jax(model.mesh.mesh),
                      bearings=_bearing_data(model), w_ref=w_ref, n_dof=n, mesh_dofs=md, jac=jac)


# --------------------------------------------------------------------------------------------
# integration
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class ScipyResult:
    """Outputs of :func:`simulate_scipy` at the sample times (NumPy, SI).

    `bearing_loads` (T, 4, 6) as `jaxgear.Response.bearing_loads`; `dte` (T,) is δ = Vᵀq;
    `force_normal` (T,); `nfev` right-hand-side calls; `wall` integration wall time, s.
    """

    ts: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    bearing_loads: np.ndarray
    dte: np.ndarray
    force_normal: np.ndarray
    nfev: int
    njev: int
    status: int
    message: str
    wall: float
    method: str


def simulate_scipy(
    system: ReducedSystem | FullSystem,
    ts: np.ndarray,
    *,
    method: str = "RK45",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step: float = np.inf,
    first_step: float | None = None,
    t_ramp: float | None = None,
) -> ScipyResult:
    """Integrate `system` from its static equilibrium (y = 0 at t = 0) with `solve_ivp`.

    **Arguments:**

    - `system`: from :func:`export_reduced` or :func:`export_full`.
    - `ts`: sample times, s, shape `(T,)` (`jaxgear.solve.sample_times`).
    - `method`: a `solve_ivp` method (`RK45`, `DOP853`, `LSODA`, `Radau`, `BDF`, ...).
    - `rtol`, `atol`: tolerances on the scaled state (the same meaning as jaxgear's).
    - `max_step`: step limit, s (jaxgear uses a quarter mesh period).
    - `first_step`: initial step, s (default: solve_ivp's choice).
    - `t_ramp`: length of the start-up ramp of the excitation, s; default `ts[0] / 2` (half
      the transient, as `jaxgear.simulate`): C¹ smoothstep $3x^2 - 2x^3$, $x = t/t_{ramp}$.

    **Returns:** a :class:`ScipyResult`.
    """
    ts = _np(ts)
    y0 = np.zeros(system.A.shape[0])
    kw: dict[str, Any] = {"method": method, "t_eval": ts, "rtol": rtol, "atol": atol, "max_step": max_step}
    if first_step is not None:
        kw["first_step"] = first_step
    if method in ("Radau", "BDF", "LSODA"):
        J = system.jac if isinstance(system, FullSystem) else system.A
        kw["jac"] = lambda t, y: J  # linear part (+ mean mesh stiffness): approximate
    t_ramp = 0.5 * float(ts[0]) if t_ramp is None else float(t_ramp)

    def fun(t, y):
        if t_ramp > 0.0 and t < t_ramp:
            x = t / t_ramp
            return system.rhs(t, y, x * x * (3.0 - 2.0 * x))
        return system.rhs(t, y)

    t0 = time.perf_counter()
    sol = solve_ivp(fun, (0.0, float(ts[-1])), y0, **kw)
    wall = time.perf_counter() - t0
    if sol.status != 0 or sol.y.shape[1] != ts.shape[0]:
        raise RuntimeError(f"solve_ivp({method}) failed: {sol.message}")
    q, qd = system.unpack(sol.y)
    q, qd = q.T, qd.T  # (T, n)
    loads = np.stack([k * (q[:, ip] - q[:, ic]) + c * (qd[:, ip] - qd[:, ic])
                      for k, c, ip, ic in system.bearings], axis=1)
    md = system.mesh_dofs
    dte, fn = np.empty(ts.shape[0]), np.empty(ts.shape[0])
    for i, t in enumerate(ts):
        _, fn[i], dte[i] = system.mesh.force(float(t), q[i, md], qd[i, md])
    return ScipyResult(ts=ts, q=q, qdot=qd, bearing_loads=loads, dte=dte, force_normal=fn,
                       nfev=int(sol.nfev), njev=int(sol.njev), status=int(sol.status),
                       message=str(sol.message), wall=wall, method=method)
