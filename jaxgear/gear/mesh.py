r"""The gear mesh element: projection vector, backlash, transmission error, mesh force.

docs/gear-mesh.md. The element joins the two **gear mesh nodes** (the bore centres of pinion
and wheel, assumed to lie in the face-width mid-plane of the mesh) with the 12 DOFs

    q = [x1 y1 z1 θx1 θy1 θz1  x2 y2 z2 θx2 θy2 θz2]      (m and rad, body frame)

Conventions (all SI; body frame of docs/conventions.md#frames-and-axes):

- **Pair layout.** The pinion (gear 1, driving) axis passes through the origin along z; the
  wheel (gear 2) axis is parallel, at the operating centre distance $a_w$ along the unit
  vector of the line of centres $e_c = (\cos\gamma, \sin\gamma, 0)$ ($\gamma$: position
  angle). $e_t = \hat z \times e_c = (-\sin\gamma, \cos\gamma, 0)$ is the common tangent of
  the pitch circles at the pitch point.
- **Flank.** `flank = +1` when the driving torque on the pinion is positive about $+z$: the
  pinion drives counter-clockwise seen from $+z$ and the wheel turns clockwise. The loaded
  flanks are then the ones whose line of action (LoA) has the unit direction
  $n_t = \sin\alpha_{wt}\,e_c + \sigma\cos\alpha_{wt}\,e_t$ with $\sigma$ = `flank`. It is
  tangent to the pinion base circle at $T_1 = r_{b1}(n_t\times\hat z)$, where the base
  circle moves along $+n_t$, so the contact point travels from $T_1$ towards $T_2$ as the
  pinion turns in its driving direction; its radial part $\sin\alpha_{wt}\,e_c$ is the
  separating one (the other tangent, with $-\sin\alpha_{wt}e_c$, would pull the gears
  together). `flank = -1` is the reverse-torque (coast / back-flank) side.
- **Flank normal.** $n = \cos\beta_b\,n_t - \sigma\sin\beta_b\,\hat z$ with the signed base
  helix angle ($\beta_b > 0$: right-hand pinion, left-hand wheel, as in
  :mod:`jaxgear.gear.geometry`). It is the outward normal of the pinion's loaded flank (it
  points from the pinion tooth into the wheel tooth): the transverse sections of a
  right-hand pinion are turned by $d\psi = \tan\beta_b\,dz/r_b$ about $+z$ per axial step
  $dz$, which moves the loaded flank along $n_t$ by $\sigma r_b\,d\psi = \sigma\tan\beta_b\,dz$,
  so locally the flank is $n_t\cdot x - \sigma\tan\beta_b\,z = $ const.
  The reaction on the pinion, $-F_n n$, has axial part $+\sigma F_n\sin\beta_b\,\hat z$: the
  right-hand rule for a right-hand driver.
- **Contact point.** The operating pitch point on the LoA in the face-width mid-plane,
  $P = r_{w1} e_c$, so $\rho_1 = r_{w1} e_c$ and $\rho_2 = -r_{w2} e_c$ with
  $r_{wk} = r_{bk}/\cos\alpha_{wt}$ and $r_{w1} + r_{w2} = a_w + \Delta a$. Both gears see
  the same physical point, so any (infinitesimal) rigid motion of the pair gives
  $\delta = 0$ exactly.
- **Deflection.** $\delta = n\cdot(u_1 + \theta_1\times\rho_1) - n\cdot(u_2 + \theta_2\times\rho_2)
  = V^\top q$ with $V = [n;\ \rho_1\times n;\ -n;\ -(\rho_2\times n)]$. $\delta > 0$ means the
  teeth are compressed (load-carrying): the pinion tooth moves into the wheel tooth.
- **Force.** $F_n = k_m\Delta_m + c_m\dot\Delta_m \ge 0$ in contact; $F_n n$ acts on the
  wheel and $-F_n n$ on the pinion at $P$, i.e. the generalised force on the 12 DOFs is
  $-F_n V$.
- **Transmission error and backlash.** $e > 0$ is a deficit of flank material along $n$ (it
  opens the loaded flank); $b$ is the half gap (the total normal backlash is $2b$).
  $\Delta_m = D(\delta + \Delta a\,(n\cdot e_c) - e;\ b(t, \Delta a))$ with the (smoothed)
  dead zone $D$. **Why the $\Delta a\,(n\cdot e_c)$ term:** a radial separation $\Delta a$
  opens *both* flanks by $\Delta a\sin\alpha_{wt}\cos\beta_b$, which is exactly the
  centre-distance term of the half gap $b(t, \Delta a)$ (docs/gear-mesh.md). The translational
  part of $\delta = V^\top q$ already contains $-\Delta a\,(n\cdot e_c)$ (the loaded-flank
  opening), so using $\delta - e$ against $b(\Delta a)$ would count it twice on the loaded
  flank and not at all on the back flank. With the correction, in loaded-flank contact
  $\Delta_m = \delta - e - b_0 - \ldots$ (the kinematic loaded-flank approach, Δa counted
  once) and in back-flank contact the gap also opens by $\Delta a\sin\alpha_{wt}\cos\beta_b$.
  The force still acts along the flank normal, $-F_n V$. $\delta$ itself (the dynamic TE
  reported) is the plain $V^\top q$.

The element's $V$ depends on time only through the operating centre distance
$a_w + \Delta a(q)$ (through $\alpha_{wt}$ and $r_{wk}$); in the body frame it does not
rotate with the base.
"""

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .geometry import (
    GearPairGeometry,
    backlash_change,
    force_components,
    operating_pressure_angle,
)

__all__ = [
    "AbstractBacklash",
    "AbstractMeshStiffness",
    "AbstractTransmissionError",
    "Backlash",
    "GearMesh",
    "HarmonicError",
    "HarmonicMeshStiffness",
    "MeshForce",
    "dead_zone",
    "equivalent_mass",
    "flank_normal",
    "gear_mesh",
    "line_of_action",
    "mesh_damping",
    "projection_vector",
    "smooth_contact_gate",
    "smooth_dead_zone",
]

Scalar = Float[Array, ""]
ScalarLike = float | Float[ArrayLike, ""]

#: default smoothing width of the dead zone as a fraction of the nominal half gap b0
EPS_FRACTION = 0.01
#: smoothing width used when there is no backlash (b0 = 0: the dead zone is then the identity
#: for any eps, so the value only needs to be positive), m
EPS_FLOOR = 1e-8


def _f(x) -> Array:
    return jnp.asarray(x, dtype=float)


def _concrete(x) -> np.ndarray | None:
    """NumPy value of `x`, or None for a JAX tracer (checks are skipped under jit/vmap)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def _check_finite(owner: str, name: str, x) -> None:
    v = _concrete(x)
    if v is not None and not np.all(np.isfinite(v)):
        shown = float(v) if v.ndim == 0 else v.tolist()
        raise ValueError(f"{owner}: {name}={shown!r} must be finite")


def _clip(da, da_max):
    return da if da_max is None else jnp.clip(da, -da_max, da_max)


def _check_flank(flank) -> None:
    if isinstance(flank, bool) or flank not in (1, -1):
        raise ValueError(
            f"flank={flank!r} must be +1 (driving torque on the pinion along +z) or -1"
        )


# --------------------------------------------------------------------------------------------
# projection vector (docs/gear-mesh.md#flank-normal-and-projection-vector)
# --------------------------------------------------------------------------------------------


def flank_normal(
    alpha_wt: ScalarLike, beta_b: ScalarLike, gamma: ScalarLike, flank: int = 1
) -> Float[Array, " 3"]:
    r"""Unit normal of the loaded flanks at the contact, in the body frame (docs/gear-mesh.md#flank-normal-and-projection-vector).

    $$n = \cos\beta_b\,(\sin\alpha_{wt}\,e_c + \sigma\cos\alpha_{wt}\,e_t)
          - \sigma\sin\beta_b\,\hat z,\qquad e_c = (\cos\gamma, \sin\gamma, 0),\
          e_t = (-\sin\gamma, \cos\gamma, 0).$$

    For `flank=+1` the transverse part is $(\sin(\alpha_{wt}-\gamma), \cos(\alpha_{wt}-\gamma))$.
    $n$ points from the pinion's loaded flank into the wheel (see the module docstring).

    **Arguments:**

    - `alpha_wt`: operating transverse pressure angle, rad.
    - `beta_b`: base helix angle, rad, signed (> 0: right-hand pinion); 0 for spur.
    - `gamma`: position angle of the wheel centre seen from the pinion centre, rad.
    - `flank`: +1 when the driving torque on the pinion is along $+z$, -1 for the reverse.

    **Returns:** $n$, shape `(3,)`, unit length.
    """
    _check_flank(flank)
    s = float(flank)
    ca, sa = jnp.cos(alpha_wt), jnp.sin(alpha_wt)
    cg, sg = jnp.cos(gamma), jnp.sin(gamma)
    cb, sb = jnp.cos(beta_b), jnp.sin(beta_b)
    # n_t = sin α e_c + σ cos α e_t
    nx = sa * cg - s * ca * sg
    ny = sa * sg + s * ca * cg
    return jnp.stack([cb * nx, cb * ny, -s * sb])


def projection_vector(
    n: Float[ArrayLike, " 3"], rho1: Float[ArrayLike, " 3"], rho2: Float[ArrayLike, " 3"]
) -> Float[Array, " 12"]:
    r"""Mesh projection vector from the flank normal and the two lever arms (docs/gear-mesh.md#flank-normal-and-projection-vector).

    $$\delta = n\cdot(u_1 + \theta_1\times\rho_1) - n\cdot(u_2 + \theta_2\times\rho_2) = V^\top q,
      \qquad V = [\,n;\ \rho_1\times n;\ -n;\ -(\rho_2\times n)\,].$$

    **Arguments:**

    - `n`: unit flank normal, shape `(3,)`.
    - `rho1`, `rho2`: vectors from the pinion / wheel mesh node to the contact point, m,
      shape `(3,)`.

    **Returns:** $V$, shape `(12,)` (units: 1 for translations, m for rotations).
    """
    n, rho1, rho2 = _f(n), _f(rho1), _f(rho2)
    return jnp.concatenate([n, jnp.cross(rho1, n), -n, -jnp.cross(rho2, n)])


def line_of_action(
    alpha_wt: ScalarLike,
    beta_b: ScalarLike,
    gamma: ScalarLike,
    rb1: ScalarLike,
    rb2: ScalarLike,
    flank: int = 1,
) -> Float[Array, " 12"]:
    r"""Projection vector $V$ of the mesh at the operating pitch point (docs/gear-mesh.md#flank-normal-and-projection-vector).

    Contact point: the operating pitch point in the face-width mid-plane,
    $\rho_1 = r_{w1}e_c$, $\rho_2 = -r_{w2}e_c$, $r_{wk} = r_{bk}/\cos\alpha_{wt}$; normal $n$
    from :func:`flank_normal`. Written out, with $\sigma$ = `flank` and
    $\psi = \alpha_{wt} - \gamma$ for $\sigma = +1$:

    $$V = [\,n;\ r_{w1}(n_z\sin\gamma, -n_z\cos\gamma, \sigma\cos\alpha_{wt}\cos\beta_b);\
            -n;\ r_{w2}(n_z\sin\gamma, -n_z\cos\gamma, \sigma\cos\alpha_{wt}\cos\beta_b)\,],$$

    so the torsional entries are $\sigma r_{b1}\cos\beta_b$ and $\sigma r_{b2}\cos\beta_b$
    (both rotations about $+z$) and for spur teeth
    $V = [\sin\psi, \cos\psi, 0, 0, 0, r_{b1}, -\sin\psi, -\cos\psi, 0, 0, 0, r_{b2}]$.

    **Arguments:**

    - `alpha_wt`: operating transverse pressure angle, rad.
    - `beta_b`: signed base helix angle, rad (> 0: right-hand pinion).
    - `gamma`: position angle of the pair, rad.
    - `rb1`, `rb2`: base radii of pinion and wheel, m.
    - `flank`: +1 when the driving torque on the pinion is along $+z$, -1 for the reverse.

    **Returns:** $V$, shape `(12,)`.
    """
    n = flank_normal(alpha_wt, beta_b, gamma, flank)
    cos_wt = jnp.cos(alpha_wt)
    e_c = jnp.stack([jnp.cos(gamma), jnp.sin(gamma), jnp.zeros_like(_f(gamma))])
    rho1 = (rb1 / cos_wt) * e_c
    rho2 = -(rb2 / cos_wt) * e_c
    return projection_vector(n, rho1, rho2)


# --------------------------------------------------------------------------------------------
# dead zone (docs/gear-mesh.md)
# --------------------------------------------------------------------------------------------


def dead_zone(
    x: Float[ArrayLike, "*batch"], b: Float[ArrayLike, "*#batch"]
) -> Float[Array, "*batch"]:
    r"""Exact backlash dead zone (docs/gear-mesh.md), not differentiable at $\pm b$.

    $D(x; b) = x - b$ for $x > b$, $0$ for $|x| \le b$, $x + b$ for $x < -b$.

    **Arguments:**

    - `x`: relative displacement along the LoA $\delta - e$, m.
    - `b`: half gap, m, $\ge 0$.

    **Returns:** $D$, m.
    """
    x, b = _f(x), _f(b)
    return jnp.where(x > b, x - b, jnp.where(x < -b, x + b, jnp.zeros_like(x)))


def smooth_dead_zone(
    x: Float[ArrayLike, "*batch"], b: Float[ArrayLike, "*#batch"], eps: Float[ArrayLike, "*#batch"]
) -> Float[Array, "*batch"]:
    r"""Smoothed backlash dead zone (docs/gear-mesh.md, "Smoothing").

    $$D_\varepsilon(x; b) = \varepsilon\,\mathrm{softplus}\!\left(\frac{x - b}{\varepsilon}\right)
      - \varepsilon\,\mathrm{softplus}\!\left(\frac{-x - b}{\varepsilon}\right),\qquad
      \mathrm{softplus}(y) = \ln(1 + e^y).$$

    Each softplus term is a smooth $\max(\cdot, 0)$ with error in $(0, \varepsilon\ln 2]$, so
    $|D_\varepsilon - D| < \varepsilon\ln 2$ everywhere (the bound is reached at $x = \pm b$
    as $b/\varepsilon \to \infty$) and the error decays like $\varepsilon e^{-|x\mp b|/\varepsilon}$
    away from the kinks. $D_\varepsilon$ is odd in $x$, smooth, with slope in $(0, 1]$
    (:func:`smooth_contact_gate`); for $b = 0$ it is exactly $x$.

    **Arguments:**

    - `x`: relative displacement along the LoA $\delta - e$, m.
    - `b`: half gap, m, $\ge 0$.
    - `eps`: smoothing width, m, > 0.

    **Returns:** $D_\varepsilon$, m.
    """
    x, b, eps = _f(x), _f(b), _f(eps)
    return eps * (jax.nn.softplus((x - b) / eps) - jax.nn.softplus((-x - b) / eps))


def smooth_contact_gate(
    x: Float[ArrayLike, "*batch"], b: Float[ArrayLike, "*#batch"], eps: Float[ArrayLike, "*#batch"]
) -> Float[Array, "*batch"]:
    r"""Smoothed contact indicator, the slope of :func:`smooth_dead_zone` (docs/gear-mesh.md).

    $$g_\varepsilon(x; b) = \frac{\partial D_\varepsilon}{\partial x}
      = \mathrm{sigmoid}\!\left(\frac{x - b}{\varepsilon}\right)
      + \mathrm{sigmoid}\!\left(\frac{-x - b}{\varepsilon}\right) \in (0, 1],$$

    $\to 1$ for $|x| > b$ (contact) and $\to 0$ for $|x| < b$ (inside the gap) as
    $\varepsilon \to 0$. It gates the mesh damping: $\dot\Delta_m = g_\varepsilon\,\dot x + \dots$

    **Arguments:**

    - `x`: relative displacement along the LoA $\delta - e$, m.
    - `b`: half gap, m, $\ge 0$.
    - `eps`: smoothing width, m, > 0.

    **Returns:** $g_\varepsilon$, -.
    """
    x, b, eps = _f(x), _f(b), _f(eps)
    return jax.nn.sigmoid((x - b) / eps) + jax.nn.sigmoid((-x - b) / eps)


def _smooth_dead_zone_db(x, b, eps):
    # ∂D_ε/∂b: the rate at which the deflection changes when the gap changes (−1 in
    # loaded-flank contact, +1 in back-flank contact, 0 inside the gap).
    return -jax.nn.sigmoid((x - b) / eps) + jax.nn.sigmoid((-x - b) / eps)


# --------------------------------------------------------------------------------------------
# mesh damping (docs/gear-mesh.md#time-varying-mesh-stiffness)
# --------------------------------------------------------------------------------------------


def equivalent_mass(I1: ScalarLike, I2: ScalarLike, rb1: ScalarLike, rb2: ScalarLike) -> Scalar:
    r"""Equivalent mass of the pair along the line of action (docs/gear-mesh.md#time-varying-mesh-stiffness).

    $$m_e = \frac{I_1 I_2}{I_1 r_{b2}^2 + I_2 r_{b1}^2}
      \quad\left(\frac{1}{m_e} = \frac{r_{b1}^2}{I_1} + \frac{r_{b2}^2}{I_2}\right).$$

    **Arguments:**

    - `I1`, `I2`: polar mass moments of inertia of pinion and wheel, kg·m².
    - `rb1`, `rb2`: base radii, m.

    **Returns:** $m_e$, kg.
    """
    I1, I2, rb1, rb2 = _f(I1), _f(I2), _f(rb1), _f(rb2)
    return I1 * I2 / (I1 * rb2**2 + I2 * rb1**2)


def mesh_damping(
    zeta: ScalarLike,
    k_mean: ScalarLike,
    I1: ScalarLike,
    I2: ScalarLike,
    rb1: ScalarLike,
    rb2: ScalarLike,
) -> Scalar:
    r"""Mesh damping coefficient $c_m = 2\zeta_m\sqrt{\bar k_m m_e}$ (docs/gear-mesh.md#time-varying-mesh-stiffness).

    $m_e$ from :func:`equivalent_mass`. With it, the torsional mesh mode of two rigid gears
    on a spring $\bar k_m$ and damper $c_m$ has damping ratio $\zeta_m$.

    **Arguments:**

    - `zeta`: mesh damping ratio $\zeta_m$, - (typically 0.03–0.17).
    - `k_mean`: mean mesh stiffness $\bar k_m$, N/m.
    - `I1`, `I2`: polar moments of inertia, kg·m².
    - `rb1`, `rb2`: base radii, m.

    **Returns:** $c_m$, N·s/m.
    """
    return 2.0 * _f(zeta) * jnp.sqrt(_f(k_mean) * equivalent_mass(I1, I2, rb1, rb2))


# --------------------------------------------------------------------------------------------
# simple mesh stiffness, transmission error, backlash
# --------------------------------------------------------------------------------------------


class AbstractMeshStiffness(eqx.Module):
    """A time-varying mesh stiffness model: $k_m(\\phi, \\Delta a)$ and its phase mean, N/m.

    Subclasses implement `__call__(phase, da)` (mesh phase in cycles, centre-distance offset
    in m) and `mean(da)`; see :class:`HarmonicMeshStiffness` and
    :mod:`jaxgear.gear.stiffness`.
    """

    @abc.abstractmethod
    def __call__(self, phase: ScalarLike, da: ScalarLike) -> Scalar:
        """Mesh stiffness, N/m."""

    @abc.abstractmethod
    def mean(self, da: ScalarLike) -> Scalar:
        """Mean of the mesh stiffness over one mesh cycle, N/m."""

    def phase_table(self, n_points: int) -> Float[Array, "2 J N"] | None:
        r"""Optional fast form for the solver: `None` (the default) or a table.

        A model of the separable form $k_m(\phi, \Delta a) = \sum_j w_j(\Delta a)\,
        g_j(\phi)$ may return $g_j$ and $\partial g_j/\partial\phi$ on `n_points` equally
        spaced phases of one mesh cycle, shape `(2, J, n_points)`, N/m, together with
        :meth:`phase_weights`; the run-time mesh force
        (:class:`jaxgear.gear.runtime.RuntimeMesh`) then interpolates the table (cubic
        Hermite) instead of calling the model. With `None` it calls the model.
        """
        return None

    def phase_weights(self, da: ScalarLike) -> Float[Array, " J"]:
        r"""The weights $w_j(\Delta a)$ of :meth:`phase_table` (only for a model that gives one)."""
        raise NotImplementedError(f"{type(self).__name__} has no phase table")


class AbstractTransmissionError(eqx.Module):
    """A static transmission error $e(t)$ along the flank normal, m (docs/gear-mesh.md)."""

    @abc.abstractmethod
    def __call__(self, t: ScalarLike, f_m: ScalarLike, f1: ScalarLike, f2: ScalarLike) -> Scalar:
        """$e(t)$, m, for mesh / pinion / wheel frequencies in Hz."""


class AbstractBacklash(eqx.Module):
    """A backlash half gap $b(t, \\Delta a)$ along the flank normal, m (docs/gear-mesh.md)."""

    b0: eqx.AbstractVar[Scalar]

    @abc.abstractmethod
    def __call__(self, t: ScalarLike, da: ScalarLike, geometry: GearPairGeometry,
                 f1: ScalarLike, f2: ScalarLike) -> Scalar:
        """Half gap, m, at time `t` (s) and centre-distance offset `da` (m)."""


class HarmonicMeshStiffness(AbstractMeshStiffness):
    r"""Mesh stiffness as a mean plus harmonics of the mesh phase (docs/gear-mesh.md#time-varying-mesh-stiffness).

    $$k_m(\phi, \Delta a) = \bar k + \sum_{j=1}^{H} K_j\cos(2\pi j\phi + \varphi_j),$$

    $\phi$ in mesh cycles. Independent of the centre-distance offset $\Delta a$ (a simple
    user model, e.g. fitted to measured or ISO 6336 $c_\gamma$ data; the
    potential-energy/slicing model lives in :mod:`jaxgear.gear.stiffness`). Any mesh
    stiffness for :class:`GearMesh` follows the same protocol: an `eqx.Module` with
    `__call__(phase, da) -> N/m` and `mean(da) -> N/m`.

    **Arguments:**

    - `k_mean`: mean stiffness $\bar k$, N/m, > 0.
    - `amplitudes`: $K_j$, N/m, shape `(H,)`, with $\sum|K_j| < \bar k$ (so $k_m > 0$).
    - `phases`: $\varphi_j$, rad, shape `(H,)`.
    """

    k_mean: Scalar = eqx.field(converter=_f)
    amplitudes: Float[Array, " harmonics"] = eqx.field(converter=_f)
    phases: Float[Array, " harmonics"] = eqx.field(converter=_f)

    def __check_init__(self):
        name = "HarmonicMeshStiffness"
        if self.amplitudes.ndim != 1 or self.amplitudes.shape != self.phases.shape:
            raise ValueError(
                f"{name}: amplitudes (shape {self.amplitudes.shape}) and phases (shape "
                f"{self.phases.shape}) must be 1-D arrays of the same length"
            )
        for field in ("k_mean", "amplitudes", "phases"):
            _check_finite(name, field, getattr(self, field))
        k, amp = _concrete(self.k_mean), _concrete(self.amplitudes)
        if k is not None and not float(k) > 0.0:
            raise ValueError(f"{name}: k_mean={float(k)!r} N/m must be > 0")
        if k is not None and amp is not None and not float(np.sum(np.abs(amp))) < float(k):
            raise ValueError(
                f"{name}: sum |amplitudes| = {float(np.sum(np.abs(amp)))!r} N/m must be smaller "
                f"than k_mean={float(k)!r} N/m (the stiffness would become <= 0)"
            )

    def __call__(self, phase: ScalarLike, da: ScalarLike) -> Scalar:
        """Mesh stiffness, N/m, at mesh phase `phase` (cycles) and offset `da` (m, unused)."""
        j = jnp.arange(1, self.amplitudes.shape[0] + 1, dtype=self.amplitudes.dtype)
        arg = 2.0 * math.pi * j * _f(phase) + self.phases
        return self.k_mean + jnp.sum(self.amplitudes * jnp.cos(arg))

    def mean(self, da: ScalarLike) -> Scalar:
        """Mean mesh stiffness over a mesh cycle, N/m (independent of `da`)."""
        return self.k_mean


class HarmonicError(AbstractTransmissionError):
    r"""Static (unloaded, geometric) transmission error along the flank normal (docs/gear-mesh.md).

    $$e(t) = \sum_{k=1}^{H} A_k\cos(2\pi k f_m t + \varphi_k)
      + e_1\cos(2\pi f_1 t + \psi_1) + e_2\cos(2\pi f_2 t + \psi_2),$$

    $f_m = z_1 f_1$, $f_1 = |\Omega_1|/2\pi$, $f_2 = f_1 z_1/z_2$ from the mesh's operating
    speed. $e > 0$ is a flank-material deficit along $n$ (it opens the loaded flank). The
    runout terms are the once-per-revolution runout of each gear **already projected on
    the flank normal**: a gear whose centre is eccentric by $E_k$ (radial runout $2E_k$
    total indicator reading) gives $e_k = E_k\cos\beta_b$ (the LoA component of the rotating
    eccentricity, times the tilt of $n$), with $\psi_k$ the eccentricity's angle to the LoA
    at $t = 0$; these put shaft-frequency sidebands around the mesh harmonics.

    **Arguments:**

    - `amplitudes`: $A_k$, m, shape `(H,)` (H = 0 allowed).
    - `phases`: $\varphi_k$, rad, shape `(H,)`.
    - `runout1`, `runout1_phase`: $e_1$ (m) and $\psi_1$ (rad) of the pinion.
    - `runout2`, `runout2_phase`: $e_2$ (m) and $\psi_2$ (rad) of the wheel.
    """

    amplitudes: Float[Array, " harmonics"] = eqx.field(converter=_f)
    phases: Float[Array, " harmonics"] = eqx.field(converter=_f)
    runout1: Scalar = eqx.field(converter=_f, default=0.0)
    runout1_phase: Scalar = eqx.field(converter=_f, default=0.0)
    runout2: Scalar = eqx.field(converter=_f, default=0.0)
    runout2_phase: Scalar = eqx.field(converter=_f, default=0.0)

    def __check_init__(self):
        name = "HarmonicError"
        if self.amplitudes.ndim != 1 or self.amplitudes.shape != self.phases.shape:
            raise ValueError(
                f"{name}: amplitudes (shape {self.amplitudes.shape}) and phases (shape "
                f"{self.phases.shape}) must be 1-D arrays of the same length"
            )
        for field in ("runout1", "runout1_phase", "runout2", "runout2_phase"):
            if getattr(self, field).ndim != 0:
                raise ValueError(
                    f"{name}: {field} must be a scalar, got shape {getattr(self, field).shape}"
                )
        for field in (
            "amplitudes",
            "phases",
            "runout1",
            "runout1_phase",
            "runout2",
            "runout2_phase",
        ):
            _check_finite(name, field, getattr(self, field))

    def __call__(self, t: ScalarLike, f_m: ScalarLike, f1: ScalarLike, f2: ScalarLike) -> Scalar:
        r"""$e(t)$, m, at time `t` (s) for mesh / pinion / wheel frequencies in Hz."""
        t = _f(t)
        k = jnp.arange(1, self.amplitudes.shape[0] + 1, dtype=self.amplitudes.dtype)
        mesh = jnp.sum(self.amplitudes * jnp.cos(2.0 * math.pi * k * f_m * t + self.phases))
        run1 = self.runout1 * jnp.cos(2.0 * math.pi * f1 * t + self.runout1_phase)
        run2 = self.runout2 * jnp.cos(2.0 * math.pi * f2 * t + self.runout2_phase)
        return mesh + run1 + run2


class Backlash(AbstractBacklash):
    r"""Backlash half gap along the flank normal (docs/gear-mesh.md).

    $$b(t, \Delta a) = b_0 + r_1\cos(2\pi f_1 t + \psi_1) + r_2\cos(2\pi f_2 t + \psi_2)
      + \tfrac12\,\Delta j_{bn}(\Delta a),$$

    where $\Delta j_{bn}$ is the exact involute change of the **total** normal backlash for a
    centre-distance change $\Delta a$ (:func:`jaxgear.gear.geometry.backlash_change`,
    $\approx 2\Delta a\sin\alpha_{wt}\cos\beta_b$), hence the factor ½ for the half gap
    ($b \approx b_0 + \Delta a\sin\alpha_{wt}\cos\beta_b$). The runout terms are the
    half-gap variations at the shaft frequencies **already projected**: a centre eccentricity
    $E_k$ changes the local centre distance by $E_k\cos(\dots)$ and so the half gap by
    $r_k = E_k\sin\alpha_{wt}\cos\beta_b$.

    **Arguments:**

    - `b0`: nominal half gap (half the total normal backlash at the nominal $a_w$), m, ≥ 0.
    - `runout1`, `runout1_phase`: $r_1$ (m) and $\psi_1$ (rad), pinion.
    - `runout2`, `runout2_phase`: $r_2$ (m) and $\psi_2$ (rad), wheel.
      $|r_1| + |r_2| \le b_0$ (the gap must not close at nominal centre distance).
    """

    b0: Scalar = eqx.field(converter=_f)
    runout1: Scalar = eqx.field(converter=_f, default=0.0)
    runout1_phase: Scalar = eqx.field(converter=_f, default=0.0)
    runout2: Scalar = eqx.field(converter=_f, default=0.0)
    runout2_phase: Scalar = eqx.field(converter=_f, default=0.0)

    def __check_init__(self):
        name = "Backlash"
        for field in ("b0", "runout1", "runout1_phase", "runout2", "runout2_phase"):
            x = getattr(self, field)
            if x.ndim != 0:
                raise ValueError(f"{name}: {field} must be a scalar, got shape {x.shape}")
            _check_finite(name, field, x)
        b0, r1, r2 = _concrete(self.b0), _concrete(self.runout1), _concrete(self.runout2)
        if b0 is not None and not float(b0) >= 0.0:
            raise ValueError(f"{name}: b0={float(b0)!r} m (half gap) must be >= 0")
        concrete = b0 is not None and r1 is not None and r2 is not None
        if concrete and abs(float(r1)) + abs(float(r2)) > float(b0):
            raise ValueError(
                f"{name}: |runout1| + |runout2| = {abs(float(r1)) + abs(float(r2))!r} m must "
                f"not exceed b0={float(b0)!r} m (the half gap would become negative)"
            )

    def __call__(
        self,
        t: ScalarLike,
        da: ScalarLike,
        geometry: GearPairGeometry,
        f1: ScalarLike,
        f2: ScalarLike,
    ) -> Scalar:
        r"""$b(t, \Delta a)$, m, at time `t` (s), offset `da` (m), shaft frequencies in Hz."""
        t = _f(t)
        run1 = self.runout1 * jnp.cos(2.0 * math.pi * f1 * t + self.runout1_phase)
        run2 = self.runout2 * jnp.cos(2.0 * math.pi * f2 * t + self.runout2_phase)
        return self.b0 + run1 + run2 + 0.5 * backlash_change(geometry, da)


# --------------------------------------------------------------------------------------------
# the element
# --------------------------------------------------------------------------------------------


class MeshForce(eqx.Module):
    r"""Everything the mesh element computes at one state (docs/gear-mesh.md).

    **Fields** (scalars unless stated):

    - `F_n`: normal mesh force $k_m\Delta_m + c_m\dot\Delta_m$, N (> 0 on the loaded flank,
      < 0 in back-flank contact).
    - `generalized_force`: $-F_n V$ on the 12 DOFs of the two mesh nodes, N and N·m, `(12,)`.
    - `delta_m`: mesh deflection $\Delta_m$ (smoothed dead zone), m.
    - `delta_m_dot`: its time derivative $\dot\Delta_m$, m/s.
    - `gate`: smoothed contact indicator $g_\varepsilon(\delta - e; b)$, -.
    - `k_m`: mesh stiffness, N/m.
    - `e`: static transmission error, m.
    - `b`: backlash half gap, m.
    - `delta`: relative displacement along the flank normal $V^\top q$ (dynamic TE), m.
    - `da`: centre-distance offset $\Delta a$, m.
    - `F_T`, `F_r`, `F_a`: tangential, radial, axial components of $F_n$, N
      (:func:`jaxgear.gear.geometry.force_components` at $a_w + \Delta a$, i.e. with the
      operating normal pressure angle $\alpha_{wn}$ and operating helix angle $\beta_w$:
      $F_T = F_n\cos\alpha_{wn}\cos\beta_w$, $F_r = F_n\sin\alpha_{wn}$,
      $F_a = F_n\cos\alpha_{wn}\sin\beta_w$). The force on the wheel is
      $F_n n = F_r e_c + \sigma F_T e_t - \sigma F_a\hat z$ ($F_a$ signed with $\beta$).
    """

    F_n: Scalar
    generalized_force: Float[Array, " 12"]
    delta_m: Scalar
    delta_m_dot: Scalar
    gate: Scalar
    k_m: Scalar
    e: Scalar
    b: Scalar
    delta: Scalar
    da: Scalar
    F_T: Scalar
    F_r: Scalar
    F_a: Scalar


class GearMesh(eqx.Module):
    r"""The gear mesh element between the pinion and wheel mesh nodes (docs/gear-mesh.md).

    $$\delta = V(\Delta a)^\top q,\quad \Delta_m = D_\varepsilon(\delta - e(t);\ b(t, \Delta a)),
      \quad F_n = k_m(\phi(t), \Delta a)\,\Delta_m + c_m\dot\Delta_m,\quad Q = -F_n V,$$

    with $\Delta a = (u_2 - u_1)\cdot e_c$, $\phi = z_1|\Omega_1|t/2\pi$. Conventions in the
    module docstring. Build it with :func:`gear_mesh`. All methods are pure and work under
    `jit`, `vmap` and `grad`.

    The contact force acts along the flank normal, $Q = -F_n V(\Delta a)$; the dependence of
    $V$, $b$ and $k_m$ on $\Delta a$ changes the operating geometry but adds no further
    generalised force (at fixed $\Delta a$, $Q = -F_n\,\partial\delta/\partial q$).

    **Fields:**

    - `geometry`: the pair (:class:`jaxgear.gear.geometry.GearPairGeometry`); `geometry.a_w`
      is the nominal operating centre distance, the wheel mesh node sits at `a_w e_c`.
    - `stiffness`: any `eqx.Module` with `__call__(phase, da)` and `mean(da)` giving N/m
      (e.g. :class:`HarmonicMeshStiffness` or the models of :mod:`jaxgear.gear.stiffness`).
    - `error`: static transmission error, :class:`HarmonicError`.
    - `backlash`: half gap, :class:`Backlash`.
    - `eps`: dead-zone smoothing width $\varepsilon$, m, > 0.
    - `c_m`: mesh damping, N·s/m, ≥ 0 (see :func:`mesh_damping`).
    - `gamma`: position angle $\gamma$ of the pair, rad.
    - `omega1`: pinion speed about $+z$, rad/s (its magnitude sets $f_1$, $f_2$, $f_m$).
    - `flank`: +1 when the driving torque on the pinion is along $+z$ (pinion driving
      counter-clockwise seen from $+z$, wheel clockwise), -1 for the reverse (static).
    - `E`, `E_ref`: Young's modulus of the gear pair, Pa (optional; both gears of one
      material), and the modulus the `stiffness` model and `c_m` were computed for (static).
      Tooth bending, shear, foundation and Hertzian compliances all scale with 1/E, so the
      element uses $k_m (E/E_{ref})$ and $c_m\sqrt{E/E_{ref}}$ ($c_m \propto \sqrt{\bar k_m}$):
      `E` is the one copy of the modulus, and a `tree_at` on it changes the stiffness, the
      damping and the contact stress together. `None`: the stiffness as given.
    - `phase0`: the mesh phase at $t = 0$, mesh cycles (static, default 0): the stiffness and
      contact-length cycles run at $\phi = z_1|\Omega_1|t/2\pi + \phi_0$. A gear train sets it
      from the geometry of the meshes that share a gear (docs/gear-trains.md#mesh-phasing);
      the TE harmonics carry their own phases (`error.phases`; the train's build shifts them
      by $2\pi k\phi_0$ too).
    """

    geometry: GearPairGeometry
    stiffness: eqx.Module  # an AbstractMeshStiffness (checked in __check_init__)
    error: HarmonicError
    backlash: Backlash
    eps: Scalar = eqx.field(converter=_f)
    c_m: Scalar = eqx.field(converter=_f)
    gamma: Scalar = eqx.field(converter=_f)
    omega1: Scalar = eqx.field(converter=_f)
    flank: int = eqx.field(static=True, default=1)
    E: Scalar | None = None
    E_ref: float | None = eqx.field(static=True, default=None)
    phase0: float = eqx.field(static=True, default=0.0)

    def __check_init__(self):
        name = "GearMesh"
        if (self.E is None) != (self.E_ref is None):
            raise ValueError(f"{name}: give both E and E_ref (Pa) or neither")
        _check_flank(self.flank)
        # bad input raises ValueError throughout jaxgear (not TypeError), hence the noqa
        if not isinstance(self.geometry, GearPairGeometry):
            raise ValueError(
                f"{name}: geometry must be a GearPairGeometry, got {type(self.geometry).__name__}"
            )
        if not isinstance(self.stiffness, AbstractMeshStiffness):
            raise ValueError(
                f"{name}: stiffness must be an AbstractMeshStiffness (__call__(phase, da) and "
                f"mean(da), N/m), got {type(self.stiffness).__name__}"
            )
        if not isinstance(self.error, HarmonicError):
            raise ValueError(
                f"{name}: error must be a HarmonicError, got {type(self.error).__name__}"
            )
        if not isinstance(self.backlash, Backlash):
            raise ValueError(
                f"{name}: backlash must be a Backlash, got {type(self.backlash).__name__}"
            )
        for field in ("eps", "c_m", "gamma", "omega1"):
            x = getattr(self, field)
            if x.ndim != 0:
                raise ValueError(f"{name}: {field} must be a scalar, got shape {x.shape}")
            _check_finite(name, field, x)
        eps, c_m = _concrete(self.eps), _concrete(self.c_m)
        if eps is not None and not float(eps) > 0.0:
            raise ValueError(f"{name}: eps={float(eps)!r} m (dead-zone smoothing) must be > 0")
        if c_m is not None and not float(c_m) >= 0.0:
            raise ValueError(f"{name}: c_m={float(c_m)!r} N*s/m (mesh damping) must be >= 0")

    # ---- material scaling ----

    @property
    def stiffness_scale(self) -> Scalar | float:
        """$E/E_{ref}$ (1 without a modulus)."""
        return 1.0 if self.E is None else self.E / self.E_ref

    def mesh_stiffness(self, phase: ScalarLike, da: ScalarLike) -> Scalar:
        """$k_m(\\phi, \\Delta a)$ at the element's modulus, N/m."""
        return self.stiffness(phase, da) * self.stiffness_scale

    def mean_stiffness(self, da: ScalarLike) -> Scalar:
        """Phase mean of the mesh stiffness at the element's modulus, N/m."""
        return self.stiffness.mean(da) * self.stiffness_scale

    @property
    def damping(self) -> Scalar:
        """Mesh damping at the element's modulus, $c_m\\sqrt{E/E_{ref}}$, N·s/m."""
        return self.c_m if self.E is None else self.c_m * jnp.sqrt(self.stiffness_scale)

    # ---- operating speed ----

    @property
    def f1(self) -> Scalar:
        r"""Pinion rotation frequency $f_1 = |\Omega_1|/2\pi$, Hz."""
        return jnp.abs(self.omega1) / (2.0 * math.pi)

    @property
    def f2(self) -> Scalar:
        r"""Wheel rotation frequency $f_2 = f_1 z_1/z_2$, Hz."""
        return self.f1 * (self.geometry.z1 / self.geometry.z2)

    @property
    def f_m(self) -> Scalar:
        r"""Mesh frequency $f_m = z_1 f_1$, Hz."""
        return self.geometry.z1 * self.f1

    def mesh_phase(self, t: ScalarLike) -> Scalar:
        r"""Mesh phase $\phi = z_1|\Omega_1|t/2\pi + \phi_0$, mesh cycles, at time `t` (s) (docs/gear-mesh.md#time-varying-mesh-stiffness)."""
        return self.f_m * _f(t) + self.phase0

    # ---- geometry ----

    @property
    def e_c(self) -> Float[Array, " 3"]:
        r"""Unit vector of the line of centres $e_c = (\cos\gamma, \sin\gamma, 0)$."""
        return jnp.stack([jnp.cos(self.gamma), jnp.sin(self.gamma), jnp.zeros_like(self.gamma)])

    def center_distance_offset(self, q: Float[ArrayLike, " 12"]) -> Scalar:
        r"""Centre-distance offset $\Delta a = (u_2 - u_1)\cdot e_c$, m (docs/gear-mesh.md#time-varying-mesh-stiffness).

        **Arguments:**

        - `q`: the 12 DOFs of the two mesh nodes, m and rad.

        **Returns:** $\Delta a$, m (> 0: the gears move apart).
        """
        q = _f(q)
        return jnp.dot(q[6:9] - q[0:3], self.e_c)

    def operating_pressure_angle(self, da: ScalarLike) -> Scalar:
        r"""$\alpha_{wt}$ at the operating centre distance $a_w + \Delta a$, rad."""
        return operating_pressure_angle(self.geometry, self.geometry.a_w + _f(da))

    def projection(self, da: ScalarLike) -> Float[Array, " 12"]:
        r"""Projection vector $V(\Delta a)$, shape `(12,)` (:func:`line_of_action`).

        Uses $\alpha_{wt}(a_w + \Delta a)$ and the pitch point at that centre distance.
        """
        alpha_wt = self.operating_pressure_angle(da)
        g = self.geometry
        return line_of_action(alpha_wt, g.beta_b, self.gamma, g.rb1, g.rb2, self.flank)

    def deflection(self, q: Float[ArrayLike, " 12"], da: ScalarLike) -> Scalar:
        r"""Relative displacement along the flank normal $\delta = V(\Delta a)^\top q$, m.

        **Arguments:**

        - `q`: the 12 DOFs, m and rad.
        - `da`: the centre-distance offset at which $V$ is taken, m (normally
          `center_distance_offset(q)`).

        **Returns:** $\delta$, m (> 0: teeth compressed).
        """
        return jnp.dot(self.projection(da), _f(q))

    def gap_coordinate(self, delta: ScalarLike, da: ScalarLike, V: Float[Array, " 12"]) -> Scalar:
        r"""Dead-zone argument before TE: $\delta + \Delta a\,(n\cdot e_c)$, m (module docstring).

        Removes the radial-separation part from $\delta$, since the half gap $b(t,\Delta a)$
        carries the centre-distance effect on both flanks.
        """
        return _f(delta) + _f(da) * jnp.dot(V[0:3], self.e_c)

    def mean_force(self, q: Float[ArrayLike, " 12"],
                   da_max: ScalarLike | None = None) -> Float[Array, " 12"]:
        r"""Generalised force of the mean mesh (static equilibrium): no TE, no runout, no damping.

        $Q = -\bar k_m(\Delta a)\,D_\varepsilon(\delta + \Delta a\,n\cdot e_c;\
        b_0 + \Delta j_{bn}(\Delta a)/2)\,V$ with the phase-averaged stiffness $\bar k_m$.
        With `da_max` (m), the geometry is evaluated at $\Delta a$ clipped to
        $[-\Delta a_{max}, \Delta a_{max}]$ (the model's validity range; the solver reports a
        state beyond it), so that no geometry check fails on a diverged state.
        """
        q = _f(q)
        da = _clip(self.center_distance_offset(q), da_max)
        V = self.projection(da)
        x = self.gap_coordinate(jnp.dot(V, q), da, V)
        b = self.backlash.b0 + 0.5 * backlash_change(self.geometry, da)
        return -self.mean_stiffness(da) * smooth_dead_zone(x, b, self.eps) * V

    def transmission_error(self, t: ScalarLike) -> Scalar:
        """Static transmission error $e(t)$, m (:class:`HarmonicError`)."""
        return self.error(t, self.f_m, self.f1, self.f2)

    def half_gap(self, t: ScalarLike, da: ScalarLike) -> Scalar:
        r"""Backlash half gap $b(t, \Delta a)$, m (:class:`Backlash`)."""
        return self.backlash(t, da, self.geometry, self.f1, self.f2)

    # ---- force ----

    def force(
        self,
        t: ScalarLike,
        q: Float[ArrayLike, " 12"],
        qdot: Float[ArrayLike, " 12"],
        ramp: ScalarLike = 1.0,
        da_max: ScalarLike | None = None,
    ) -> MeshForce:
        r"""Mesh force and the quantities behind it (docs/gear-mesh.md).

        $$x = \delta - e,\quad \Delta_m = D_\varepsilon(x; b),\quad
          \dot\Delta_m = g_\varepsilon(x; b)\,\dot x + \frac{\partial D_\varepsilon}{\partial b}\dot b,
          \quad F_n = k_m\Delta_m + c_m\dot\Delta_m,\quad Q = -F_n V,$$

        where $\dot x$ and $\dot b$ are exact total time derivatives along $(1, \dot q)$
        (including $\dot e$, the runout rates and the change of $V$ and $b$ with
        $\Delta a$). The damping acts only in contact: inside the gap both $g_\varepsilon$
        and $\partial D_\varepsilon/\partial b$ vanish.

        **Arguments:**

        - `t`: time, s.
        - `q`: the 12 DOFs of the two mesh nodes, m and rad.
        - `qdot`: their velocities, m/s and rad/s.
        - `ramp`: factor in [0, 1] on the time-varying parts (stiffness fluctuation about its
          mean, TE, runouts); 1 (the default) is the physical element. The solver ramps it
          from 0 to 1 during the start-up transient so that the slow modes are not kicked by
          suddenly switching on the excitation (`jaxgear.solve`).
        - `da_max`: optional validity half-range of Δa, m: the geometry is evaluated at Δa
          clipped to it (as in :meth:`mean_force`); `MeshForce.da` is the unclipped offset.

        **Returns:** a :class:`MeshForce`.
        """
        t, q, qdot = _f(t), _f(q), _f(qdot)
        ramp = _f(ramp)

        def x_and_b(t, q):
            da_q = self.center_distance_offset(q)
            da = _clip(da_q, da_max)
            V = self.projection(da)
            delta = jnp.dot(V, q)
            e = ramp * self.transmission_error(t)
            # runout part of the half gap ramped (half_gap(t, 0) − b0 is the runout alone)
            b = self.half_gap(t, da) + (ramp - 1.0) * (self.half_gap(t, 0.0) - self.backlash.b0)
            return (self.gap_coordinate(delta, da, V) - e, b), (da, da_q, V, delta, e)

        (x, b), (xdot, bdot), (da, da_q, V, delta, e) = jax.jvp(
            x_and_b, (t, q), (jnp.ones_like(t), qdot), has_aux=True
        )
        delta_m = smooth_dead_zone(x, b, self.eps)
        gate = smooth_contact_gate(x, b, self.eps)
        delta_m_dot = gate * xdot + _smooth_dead_zone_db(x, b, self.eps) * bdot
        k_m = self.mesh_stiffness(self.mesh_phase(t), da)
        k_m = k_m + (ramp - 1.0) * (k_m - self.mean_stiffness(da))
        F_n = k_m * delta_m + self.damping * delta_m_dot
        F_T, F_r, F_a = force_components(self.geometry, F_n, self.geometry.a_w + da)
        return MeshForce(
            F_n=F_n,
            generalized_force=-F_n * V,
            delta_m=delta_m,
            delta_m_dot=delta_m_dot,
            gate=gate,
            k_m=k_m,
            e=e,
            b=b,
            delta=delta,
            da=da_q,
            F_T=F_T,
            F_r=F_r,
            F_a=F_a,
        )

    def linearised_stiffness(self, da: ScalarLike = 0.0) -> Float[Array, "12 12"]:
        r"""Linearised (mean, in-contact) mesh stiffness matrix $\bar k_m V V^\top$, N/m.

        Symmetric positive semi-definite of rank one (docs/gear-mesh.md#flank-normal-and-projection-vector, docs/equations.md#the-equations $K_m$).

        **Arguments:**

        - `da`: centre-distance offset, m.

        **Returns:** shape `(12, 12)`.
        """
        V = self.projection(da)
        return self.mean_stiffness(_f(da)) * jnp.outer(V, V)

    def linearised_damping(self, da: ScalarLike = 0.0) -> Float[Array, "12 12"]:
        r"""Linearised (in-contact) mesh damping matrix $c_m V V^\top$, N·s/m."""
        V = self.projection(da)
        return self.damping * jnp.outer(V, V)


def gear_mesh(
    geometry: GearPairGeometry,
    stiffness: eqx.Module,
    *,
    omega1: ScalarLike | int,
    gamma: ScalarLike | int = 0.0,
    flank: int = 1,
    error: HarmonicError | None = None,
    backlash: Backlash | None = None,
    eps: ScalarLike | int | None = None,
    c_m: ScalarLike | int | None = None,
    zeta: ScalarLike | int | None = None,
    I1: ScalarLike | int | None = None,
    I2: ScalarLike | int | None = None,
) -> GearMesh:
    r"""Build a :class:`GearMesh` with defaults filled in (docs/gear-mesh.md).

    **Arguments:**

    - `geometry`: the pair.
    - `stiffness`: the mesh stiffness Module (`__call__(phase, da)`, `mean(da)`, N/m).
    - `omega1`: pinion speed about $+z$, rad/s.
    - `gamma`: position angle, rad (default 0: wheel on the $+x$ side).
    - `flank`: +1 (driving torque on the pinion along $+z$) or -1.
    - `error`: static transmission error (default: none).
    - `backlash`: half gap (default: zero backlash, `Backlash(b0=0)`).
    - `eps`: dead-zone smoothing width, m; default `EPS_FRACTION * b0` (1 % of the nominal
      half gap), or `EPS_FLOOR` when `b0 = 0` (where the smoothed dead zone is exact for
      any ε).
    - `c_m`: mesh damping, N·s/m; or give
    - `zeta`, `I1`, `I2`: damping ratio and polar inertias (kg·m²) for
      $c_m = 2\zeta\sqrt{\bar k_m(0)\,m_e}$ (:func:`mesh_damping`). Neither: $c_m = 0$.

    **Returns:** a :class:`GearMesh`.

    **Raises:** `ValueError` naming the field and value for bad or conflicting input.
    """
    if error is None:
        error = HarmonicError(amplitudes=jnp.zeros((0,)), phases=jnp.zeros((0,)))
    if backlash is None:
        backlash = Backlash(b0=0.0)
    if eps is None:
        b0 = _concrete(backlash.b0)
        if b0 is not None and float(b0) == 0.0:
            eps = EPS_FLOOR
        else:
            eps = EPS_FRACTION * backlash.b0
    if zeta is not None:
        if c_m is not None:
            raise ValueError(
                f"gear_mesh: give either c_m={c_m!r} N*s/m or zeta={zeta!r} (with I1, I2), not both"
            )
        if I1 is None or I2 is None:
            raise ValueError(
                f"gear_mesh: zeta={zeta!r} needs the polar inertias I1 and I2 (got I1={I1!r}, "
                f"I2={I2!r})"
            )
        for name, v in (("zeta", zeta), ("I1", I1), ("I2", I2)):
            val = _concrete(v)
            if val is not None and not (
                np.isfinite(val) and (val >= 0.0 if name == "zeta" else val > 0.0)
            ):
                bound = ">= 0" if name == "zeta" else "> 0 kg*m^2"
                raise ValueError(f"gear_mesh: {name}={float(val)!r} must be finite and {bound}")
        c_m = mesh_damping(zeta, stiffness.mean(0.0), I1, I2, geometry.rb1, geometry.rb2)
    elif c_m is None:
        c_m = 0.0
    return GearMesh(
        geometry=geometry,
        stiffness=stiffness,
        error=error,
        backlash=backlash,
        eps=eps,
        c_m=c_m,
        gamma=gamma,
        omega1=omega1,
        flank=flank,
    )
