r"""Natural frequencies, mode shapes, energy fractions, whirl and Campbell diagrams (docs/modes.md).

The coupled model is linearised at its static equilibrium $q_s$ (docs/equations.md) in the full
condensed coordinates (not only the Ritz basis):

$$M\ddot x + (Ω_1 G_1 + Ω_2 G_2)\dot x + K_t x = 0,\qquad
  K_t = K_{lin} - \partial_q F_{nl,mean}(q_s) - \partial_q F_{base}(q_s),$$

with the mean mesh stiffness at the static centre distance and dead-zone state, every
nonlinear bearing's tangent stiffness, and (for a rotating base) the centripetal stiffness.
Damping other than the gyroscopic terms is left out: the modes are those of the undamped,
gyroscopic system. The quadratic eigenproblem $(λ^2 M + λ G + K_t)x = 0$ is solved in state
space, $λ = iω$; each mode is reported once, with $ω > 0$.

**Energy fractions.** With the (complex) shape $x$, the strain energy of a part is
$\tfrac12 \mathrm{Re}(x^H K_p x)$ and its kinetic energy $\tfrac12 ω^2 x^H M_p x$, where
$\sum_p K_p = K_t$ (each shaft, the casing, each bearing, the mesh spring, the load coupling,
the base-motion stiffness) and $\sum_p M_p = M$ (each shaft, the casing; bearings, mesh and
coupling are massless). Each set of fractions sums to one.

**Whirl.** For each shaft the whirl measure is
$w = -2\,\mathrm{sgn}(Ω)\sum \mathrm{Im}(\bar X Y) / \sum(|X|^2 + |Y|^2)$ over the shaft's
node translations $(X, Y) = (u_x, u_y)$ and tilts $(θ_x, θ_y)$: $+1$ for a circular orbit in
the shaft's direction of rotation (forward), $-1$ against it (backward), 0 for a planar
(or torsional, axial) motion. A mode's label comes from the shaft with more kinetic energy:
`forward` for $w > 0.1$, `backward` for $w < -0.1$, `-` otherwise or at standstill.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from .gearbox import Gearbox, nonlinear_elements
from .maneuver import AbstractManeuver, LevelFlight
from .units import RPM

if TYPE_CHECKING:
    import matplotlib.figure

__all__ = [
    "Campbell",
    "Modes",
    "campbell",
    "campbell_data",
    "gyroscopic_modes",
    "modes",
    "whirl_measure",
]

#: |whirl measure| below which a mode gets no whirl label
WHIRL_THRESHOLD = 0.1


def gyroscopic_modes(
    M: np.ndarray, K: np.ndarray, G: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Undamped gyroscopic modes: $(λ^2 M + λ G + K)x = 0$, $λ = iω$, $ω > 0$ ascending.

    **Arguments:**

    - `M`: mass matrix, kg, `(n, n)` (symmetric positive definite).
    - `K`: stiffness matrix, N/m, `(n, n)` (its symmetric part is used when `G` is None or
      zero and `K` is symmetric to round-off; otherwise the general problem).
    - `G`: the speed-dependent skew matrix (Σ Ω_i G_i), N·s/m, or None.

    **Returns:** `(omega, X)`: circular frequencies, rad/s, `(k,)`, ascending, and shapes
    `(n, k)` (complex), each scaled so that its largest component is real and 1.
    """
    M = np.asarray(M, dtype=float)
    K = np.asarray(K, dtype=float)
    n = M.shape[0]
    sym = np.max(np.abs(K - K.T)) <= 1e-12 * max(np.max(np.abs(K)), 1e-300)
    if (G is None or not np.any(np.asarray(G))) and sym:
        lam, X = scipy.linalg.eigh(0.5 * (K + K.T), M)
        w = np.sqrt(np.maximum(lam, 0.0))
        X = X.astype(complex)
    else:
        Gm = np.zeros((n, n)) if G is None else np.asarray(G, dtype=float)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -Gm]])
        B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
        lam, Z = scipy.linalg.eig(A, B)
        keep = np.isfinite(lam) & (lam.imag > 0.0)
        lam, Z = lam[keep], Z[:n, keep]
        order = np.argsort(lam.imag)
        w, X = lam.imag[order], Z[:, order]
    j = np.argmax(np.abs(X), axis=0)
    X = X / X[j, np.arange(X.shape[1])][None, :]
    return w, X


def whirl_measure(
    X: np.ndarray, ix: Sequence[int] | np.ndarray, iy: Sequence[int] | np.ndarray,
    spin: float = 1.0
) -> np.ndarray:
    r"""Whirl measure of complex shapes on pairs of x/y DOFs (module docstring), `(k,)`.

    $w = -2\,\mathrm{sgn}(\mathrm{spin}) \sum \mathrm{Im}(\bar X_x X_y) / \sum(|X_x|^2+|X_y|^2)$
    in $[-1, 1]$: $+1$ circular forward (with a spin about $+z$ when `spin > 0`), $-1$ circular
    backward, 0 planar; zero when `spin == 0`.

    **Arguments:** `X` `(n, k)` complex shapes; `ix`, `iy`: the x and y DOF of each pair;
    `spin`: the shaft's spin speed about $+z$ (only its sign is used), rad/s.
    """
    Xx, Xy = X[np.asarray(ix)], X[np.asarray(iy)]
    num = -2.0 * np.sum(np.imag(np.conj(Xx) * Xy), axis=0)
    den = np.sum(np.abs(Xx) ** 2 + np.abs(Xy) ** 2, axis=0)
    return np.sign(spin) * num / np.maximum(den, 1e-300)


@dataclasses.dataclass(frozen=True)
class Modes:
    """Modes of the linearised model (module docstring), ascending in frequency.

    **Fields:**

    - `frequency`: natural frequencies, Hz, `(k,)`.
    - `shapes`: mode shapes in the full condensed coordinates, `(n, k)` complex (real at
      standstill), largest component 1.
    - `parts`: names of the energy parts (`shaft:<name>`, `casing`, `bearing:<name>`, `mesh`,
      `load_coupling`, `base_motion`).
    - `strain_fraction`, `kinetic_fraction`: `(k, len(parts))`, each row sums to one.
    - `whirl`: whirl measure per shaft, `(k, 2)` (driving, driven), in [−1, 1].
    - `whirl_label`: `forward`, `backward` or `-` per mode.
    - `speed`: input speed, rad/s; `rpm`: the same in r/min.
    - `dof_names`: one label per DOF (`<substructure>.<node>.<ux|uy|uz|rx|ry|rz>` or
      `<substructure>.mode<i>`).
    """

    frequency: np.ndarray
    shapes: np.ndarray
    parts: tuple[str, ...]
    strain_fraction: np.ndarray
    kinetic_fraction: np.ndarray
    whirl: np.ndarray
    whirl_label: tuple[str, ...]
    speed: float
    dof_names: tuple[str, ...]

    @property
    def rpm(self) -> float:
        return self.speed / RPM

    def __len__(self) -> int:
        return self.frequency.shape[0]

    def table(self) -> list[dict[str, Any]]:
        """One row per mode: `mode`, `frequency_Hz`, `whirl`, the dominant strain and kinetic
        parts and every energy fraction (`strain_<part>`, `kinetic_<part>`)."""
        rows = []
        for i in range(len(self)):
            r: dict[str, Any] = {"mode": i + 1, "frequency_Hz": float(self.frequency[i]),
                                 "whirl": self.whirl_label[i],
                                 "whirl_driving": float(self.whirl[i, 0]),
                                 "whirl_driven": float(self.whirl[i, 1]),
                                 "strain_dominant": self.parts[int(np.argmax(self.strain_fraction[i]))],
                                 "kinetic_dominant": self.parts[int(np.argmax(self.kinetic_fraction[i]))]}
            for p, s, k in zip(self.parts, self.strain_fraction[i], self.kinetic_fraction[i]):
                r[f"strain_{p}"] = float(s)
                r[f"kinetic_{p}"] = float(k)
            rows.append(r)
        return rows

    def to_xarray(self):
        """An `xarray.Dataset` with coordinates `mode`, `part`, `dof`, `shaft`."""
        import xarray as xr

        k = len(self)
        mode = np.arange(1, k + 1)
        ds = xr.Dataset(
            {
                "frequency": ("mode", self.frequency, {"units": "Hz",
                                                       "long_name": "natural frequency"}),
                "shape_real": (("dof", "mode"), self.shapes.real,
                               {"long_name": "mode shape, real part (largest component 1)"}),
                "shape_imag": (("dof", "mode"), self.shapes.imag,
                               {"long_name": "mode shape, imaginary part"}),
                "strain_fraction": (("mode", "part"), self.strain_fraction,
                                    {"units": "1", "long_name": "strain energy fraction"}),
                "kinetic_fraction": (("mode", "part"), self.kinetic_fraction,
                                     {"units": "1", "long_name": "kinetic energy fraction"}),
                "whirl": (("mode", "shaft"), self.whirl,
                          {"units": "1", "long_name": "whirl measure (+1 forward, -1 backward)"}),
                "whirl_label": ("mode", np.asarray(self.whirl_label, dtype=str)),
            },
            coords={"mode": mode, "part": list(self.parts), "dof": list(self.dof_names),
                    "shaft": ["driving", "driven"]},
            attrs={"speed_rad_s": self.speed, "speed_rpm": self.rpm,
                   "definitions": "docs/modes.md"},
        )
        return ds


# ------------------------------------------------------------------ the linearised model


def _dof_names(model: Gearbox) -> tuple[str, ...]:
    comps = ("ux", "uy", "uz", "rx", "ry", "rz")
    names = []
    for s in model.substructures:
        for nd in s.node_names:
            names += [f"{s.name}.{nd}.{c}" for c in comps]
        names += [f"{s.name}.mode{i + 1}" for i in range(s.n_modes)]
    return tuple(names)


def _scatter(n, k6, ip, ic):
    A = np.zeros((n, n))
    ip = np.asarray(ip)
    A[np.ix_(ip, ip)] += k6
    if ic is not None:
        ic = np.asarray(ic)
        A[np.ix_(ic, ic)] += k6
        A[np.ix_(ip, ic)] -= k6
        A[np.ix_(ic, ip)] -= k6
    return A


@eqx.filter_jit
def _tangents(model: Gearbox, maneuver: AbstractManeuver):
    """q_s, the element tangents (−∂g/∂q on each element's DOFs) and the base-load stiffness."""
    from .solve import static_equilibrium

    q_s, result = static_equilibrium(model, maneuver, throw=False)
    elements = nonlinear_elements(model)
    tangents = tuple(-jax.jacfwd(e.static_force)(q_s[np.asarray(e.dofs)]) for e in elements)
    base = model.base_loads()
    idx = np.asarray(base.idx)
    zeros = jnp.zeros(model.n_dof)
    if maneuver.rotating:
        B = jax.jacfwd(lambda q: base(maneuver, 0.0, q[idx], zeros[idx]))(zeros)
    else:
        B = jnp.zeros((model.n_dof, model.n_dof))
    return q_s, result, tangents, -B


def _parts(model: Gearbox, maneuver: AbstractManeuver):
    """The stiffness and mass parts (name, K_p, M_p) that sum to K_t and M."""
    from .results import RESULTS

    _, result, tangents, Kbase = _tangents(model, maneuver)
    if not bool(result == RESULTS.successful):
        raise ValueError("modes: the static equilibrium did not converge; the model cannot "
                         "be linearised there")
    n = model.n_dof
    elements = nonlinear_elements(model)
    parts_K: dict[str, np.ndarray] = {}
    parts_M: dict[str, np.ndarray] = {}
    labels = ("shaft:" + model.substructures[0].name, "shaft:" + model.substructures[1].name)
    for i, s in enumerate(model.substructures):
        o = model.offsets[i]
        name = labels[i] if i < 2 else "casing"
        Kp, Mp = np.zeros((n, n)), np.zeros((n, n))
        Kp[o:o + s.n_dof, o:o + s.n_dof] = np.asarray(s.stiffness)
        Mp[o:o + s.n_dof, o:o + s.n_dof] = np.asarray(s.M)
        parts_K[name], parts_M[name] = Kp, Mp
    el_by_bearing = {}
    for e, T in zip(elements[1:], tangents[1:]):
        el_by_bearing[e.bearing.name] = (e, np.asarray(T))
    for b in model.bearings:
        # the constant part the gearbox folds into K (stiffness_matrix), plus, for a
        # nonlinear bearing, the tangent of the rest (force − K_fold x) at the static state
        K0 = np.asarray(b.fold_linearisation()[0])
        Kp = _scatter(n, K0, b.shaft_dofs, b.casing_dofs)
        if b.name in el_by_bearing:
            e, T = el_by_bearing[b.name]
            d = np.asarray(e.dofs)
            Kp[np.ix_(d, d)] += T
        parts_K[f"bearing:{b.name}"] = Kp
    Km = np.zeros((n, n))
    md = np.asarray(elements[0].dofs)
    Km[np.ix_(md, md)] = np.asarray(tangents[0])
    parts_K["mesh"] = Km
    Kc = np.zeros((n, n))
    Kc[model.output_dof, model.output_dof] = float(model.load_stiffness)
    parts_K["load_coupling"] = Kc
    if maneuver.rotating:
        parts_K["base_motion"] = np.asarray(Kbase)
    names = tuple(parts_K)
    zero = np.zeros((n, n))
    return names, [parts_K[p] for p in names], [parts_M.get(p, zero) for p in names]


def modes(
    model: Gearbox,
    speed: float | None = None,
    *,
    maneuver: AbstractManeuver | None = None,
    max_frequency: float | None = None,
) -> Modes:
    """Natural frequencies and mode shapes of `model` linearised at its static state (docs/modes.md).

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `speed`: input speed, rad/s (> 0, finite); default the model's own speed. The input
      torque, the static state and the gyroscopic terms follow it (`eqx.tree_at` on
      `model.speed`, no rebuild). Use :data:`jaxgear.units.RPM` to convert from r/min.
    - `maneuver`: the base motion of the static state (default 1 g level flight).
    - `max_frequency`: keep the modes up to this frequency, Hz (default: all).

    **Returns:** :class:`Modes` (`.to_xarray()` for a labelled dataset).
    """
    if len(model.meshes) != 1 or model.n_shafts != 2:
        raise NotImplementedError(
            f"modes: a gear train ({model.n_shafts} shafts, {len(model.meshes)} meshes) is not "
            "supported yet: the energy split and the whirl labels assume two shafts and one mesh "
            "(docs/modes.md)")
    if speed is not None:
        speed = float(speed)
        if not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"modes: speed={speed!r} rad/s must be finite and > 0")
        model = eqx.tree_at(lambda m: m.speed, model, jnp.asarray(speed))
    if max_frequency is not None and not (max_frequency > 0):
        raise ValueError(f"modes: max_frequency={max_frequency!r} Hz must be > 0")
    maneuver = LevelFlight() if maneuver is None else maneuver
    names, Kp, Mp = _parts(model, maneuver)
    K = sum(Kp)
    M = np.asarray(model.mass_matrix())
    spin = np.asarray(model.spin)
    G = np.zeros_like(M)
    for i in range(2):
        s, o = model.substructures[i], model.offsets[i]
        G[o:o + s.n_dof, o:o + s.n_dof] += spin[i] * np.asarray(s.G)
    w, X = gyroscopic_modes(M, K, G)
    if max_frequency is not None:
        keep = w / (2 * np.pi) <= max_frequency
        w, X = w[keep], X[:, keep]
    strain = np.stack([np.real(np.einsum("ik,ij,jk->k", np.conj(X), 0.5 * (P + P.T), X))
                       for P in Kp], axis=1)
    kinetic = np.stack([np.real(np.einsum("ik,ij,jk->k", np.conj(X), P, X)) * w**2
                        for P in Mp], axis=1)
    strain_f = strain / np.sum(strain, axis=1, keepdims=True)
    kinetic_f = kinetic / np.sum(kinetic, axis=1, keepdims=True)
    whirl = np.zeros((w.shape[0], 2))
    for i in range(2):
        s, o = model.substructures[i], model.offsets[i]
        nodes = o + 6 * np.arange(len(s.node_names))
        ix = np.concatenate([nodes, nodes + 3])
        whirl[:, i] = whirl_measure(X, ix, ix + 1, float(spin[i]))
    dom = np.argmax(kinetic_f[:, :2], axis=1)
    wd = whirl[np.arange(w.shape[0]), dom]
    labels = tuple("forward" if v > WHIRL_THRESHOLD else "backward" if v < -WHIRL_THRESHOLD
                   else "-" for v in wd)
    return Modes(frequency=w / (2 * np.pi), shapes=X, parts=names, strain_fraction=strain_f,
                 kinetic_fraction=kinetic_f, whirl=whirl, whirl_label=labels,
                 speed=float(model.speed), dof_names=_dof_names(model))


# ----------------------------------------------------------------------------- Campbell


@dataclasses.dataclass(frozen=True)
class Campbell:
    """Natural frequencies against speed, with the excitation orders and their crossings.

    **Fields:** `rpm` `(s,)`; `frequency` `(s, k)`, Hz (mode k by ascending frequency at each
    speed, NaN beyond the modes kept); `whirl_label` `(s, k)`; `orders`: name → frequency per
    r/min, Hz (`f = order · rpm`); `crossings`: list of `(order name, mode index, rpm, Hz)`
    where an order line crosses a mode's frequency (linear interpolation between speeds).
    """

    rpm: np.ndarray
    frequency: np.ndarray
    whirl_label: np.ndarray
    orders: dict[str, float]
    crossings: list[tuple[str, int, float, float]]


def _check_rpm(rpm, where: str) -> np.ndarray:
    r = np.atleast_1d(np.asarray(rpm, dtype=float))
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"{where}: rpm is empty; give at least one speed in r/min")
    bad = ~np.isfinite(r) | (r <= 0)
    if np.any(bad):
        raise ValueError(f"{where}: rpm={float(r[bad][0])!r} r/min: every speed must be finite "
                         "and > 0")
    return r


def campbell_data(
    model: Gearbox,
    rpm: Sequence[float] | np.ndarray,
    *,
    maneuver: AbstractManeuver | None = None,
    max_frequency: float | None = None,
    mesh_harmonics: int = 2,
) -> Campbell:
    """The data of a Campbell diagram: the modes at each speed (docs/modes.md#campbell-diagram).

    **Arguments:**

    - `model`: a built gearbox.
    - `rpm`: input speeds, r/min (finite, > 0).
    - `maneuver`: the base motion of the static state (default 1 g level flight).
    - `max_frequency`: modes up to this frequency, Hz (default: the case's cut-off frequency).
    - `mesh_harmonics`: number of mesh-order lines (1×, 2×, ... the mesh frequency).

    **Returns:** :class:`Campbell`.
    """
    r = _check_rpm(rpm, "campbell")
    if max_frequency is None:
        max_frequency = float(model.settings.cutoff_frequency)
    z1, z2 = model.teeth
    orders = {"1x driving shaft": 1.0 / 60.0, "1x driven shaft": z1 / z2 / 60.0}
    for h in range(1, mesh_harmonics + 1):
        orders[f"{h}x mesh"] = h * z1 / 60.0
    ms = [modes(model, float(x) * RPM, maneuver=maneuver, max_frequency=max_frequency) for x in r]
    k = max(len(m) for m in ms)
    F = np.full((r.size, k), np.nan)
    lab = np.full((r.size, k), "-", dtype=object)
    for i, m in enumerate(ms):
        F[i, :len(m)] = m.frequency
        lab[i, :len(m)] = m.whirl_label
    crossings = []
    for name, per_rpm in orders.items():
        for j in range(k):
            d = F[:, j] - per_rpm * r
            for i in range(r.size - 1):
                if np.isfinite(d[i]) and np.isfinite(d[i + 1]) and d[i] * d[i + 1] < 0:
                    a = d[i] / (d[i] - d[i + 1])
                    rc = r[i] + a * (r[i + 1] - r[i])
                    crossings.append((name, j, float(rc), float(per_rpm * rc)))
    return Campbell(rpm=r, frequency=F, whirl_label=lab, orders=orders, crossings=crossings)


def campbell(
    model: Gearbox,
    rpm: Sequence[float] | np.ndarray,
    *,
    maneuver: AbstractManeuver | None = None,
    max_frequency: float | None = None,
    mesh_harmonics: int = 2,
    data: Campbell | None = None,
) -> matplotlib.figure.Figure:
    """A Campbell diagram (matplotlib `Figure`): natural frequencies against input speed, the
    shaft-order and mesh-order lines, and their crossings marked (docs/modes.md#campbell-diagram).

    Arguments as :func:`campbell_data` (or `data`, already computed). Forward-whirl points are
    drawn as up triangles, backward as down triangles, others as dots.
    """
    import matplotlib.pyplot as plt

    cd = data if data is not None else campbell_data(
        model, rpm, maneuver=maneuver, max_frequency=max_frequency, mesh_harmonics=mesh_harmonics)
    fig, ax = plt.subplots(figsize=(8, 5.5), layout="constrained")
    r = cd.rpm
    for j in range(cd.frequency.shape[1]):
        ax.plot(r, cd.frequency[:, j], color="0.6", lw=0.8)
    for lab, marker in (("forward", "^"), ("backward", "v"), ("-", ".")):
        sel = cd.whirl_label == lab
        ii, jj = np.nonzero(sel)
        if ii.size:
            ax.plot(r[ii], cd.frequency[ii, jj], marker, ms=3, ls="none", color="C0",
                    label={"forward": "forward whirl", "backward": "backward whirl",
                           "-": "no whirl"}[lab])
    fmax = np.nanmax(cd.frequency) if np.any(np.isfinite(cd.frequency)) else 1.0
    for i, (name, per_rpm) in enumerate(cd.orders.items()):
        ax.plot(r, per_rpm * r, ls="--", lw=1.2, color=f"C{i + 1}", label=name)
    if cd.crossings:
        cr = np.array([(c[2], c[3]) for c in cd.crossings])
        ax.plot(cr[:, 0], cr[:, 1], "o", mfc="none", mec="k", ms=7, label="crossing")
    ax.set_ylim(0.0, 1.05 * fmax)
    ax.set_xlim(r.min(), r.max())
    ax.set_xlabel("input speed [r/min]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"Campbell diagram ({model.name})")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.campbell = cd  # the data behind the figure
    return fig
