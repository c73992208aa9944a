r"""Reductions of a :class:`jaxgear.Response` to the numbers engineers report (docs/outputs.md).

The reductions are pure JAX (differentiable, vmappable); the peak picker works on NumPy
arrays outside jit. Time windows are whole numbers of mesh
periods (`jaxgear.solve.sample_times`), so single-frequency amplitudes are taken by projecting
the signal on $e^{-i2πft}$ at exactly that frequency, which is leakage-free for whole periods:

$$A(f) = \frac{2}{N}\Big|\sum_n (x_n - \bar x)\, e^{-i 2π f t_n}\Big|.$$

Spectra are one-sided amplitude spectra (`amplitude_spectrum`): a sinusoid of amplitude A
appears as a line of height A.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .bearing import bearing_load_components

if TYPE_CHECKING:
    from .gearbox import Gearbox
    from .solve import Response

__all__ = [
    "BEARING_METRIC_NAMES",
    "LABELLED_HARMONICS",
    "LIFE_METRIC_NAMES",
    "RENAMED",
    "SUMMARY_NAMES",
    "JaxgearWarning",
    "SampleRateWarning",
    "SpectralPeak",
    "alias_frequency",
    "amplitude_at",
    "amplitude_spectrum",
    "bearing_names_of",
    "check_sample_rate",
    "label_frequency",
    "life_names_of",
    "mean",
    "model_bearing_names",
    "model_summary_names",
    "n_bearings_of",
    "peak_to_peak",
    "per_mesh_name",
    "rms",
    "sample_rate_of",
    "spectral_peaks",
    "std",
    "summarize",
    "summary_names",
]


def mean(x: Float[Array, " T"]) -> Float[Array, ""]:
    r"""Time mean $\bar x$ of the samples."""
    return jnp.mean(x)


def rms(x: Float[Array, " T"], *, about_mean: bool = False) -> Float[Array, ""]:
    r"""Plain root mean square $\sqrt{\overline{x^2}}$ (`about_mean=True`: :func:`std`).

    The 1e-300 under the root keeps the gradient finite at x = 0.
    """
    if about_mean:
        x = x - jnp.mean(x)
    return jnp.sqrt(jnp.mean(x**2) + 1e-300)


def std(x: Float[Array, " T"]) -> Float[Array, ""]:
    r"""Standard deviation about the mean, $\sqrt{\overline{(x - \bar x)^2}}$ (population form)."""
    return rms(x, about_mean=True)


def peak_to_peak(x: Float[Array, " T"]) -> Float[Array, ""]:
    return jnp.max(x) - jnp.min(x)


def amplitude_at(x: Float[Array, " T"], ts: Float[Array, " T"], f: float) -> Float[Array, ""]:
    """Amplitude of the component of `x` at frequency `f` (Hz), by projection."""
    xc = x - jnp.mean(x)
    ph = 2.0 * jnp.pi * f * (ts - ts[0])
    re = jnp.mean(xc * jnp.cos(ph))
    im = jnp.mean(xc * jnp.sin(ph))
    return 2.0 * jnp.sqrt(re**2 + im**2 + 1e-300)


def sample_rate_of(ts) -> float:
    """The sampling rate (Hz) of the uniformly spaced times `ts` (s), from the whole span.

    Rounded to µHz so that the round-off of the sample times does not show in frequency axes.
    """
    ts = np.asarray(ts, dtype=float)
    n = ts.shape[-1]
    if n < 2:
        raise ValueError(f"sample_rate_of: need at least 2 sample times, got {n}")
    return round((n - 1) / float(ts[..., -1].max() - ts[..., 0].max()), 6)


def amplitude_spectrum(x, sample_rate: float, *, axis: int = -1):
    r"""One-sided amplitude spectrum of `x` along `axis` (mean removed): `(frequencies, amplitudes)`.

    $A_0 = |X_0|/N$ and $A_k = 2|X_k|/N$ for $k ≥ 1$ with $X = \mathrm{rfft}(x - \bar x)$, so a
    sinusoid of amplitude A that fits a whole number of times into the window is a line of
    height A. This is the one spectrum of jaxgear: the results files, the figures and the CLI
    all use it. NumPy in gives NumPy out (float64 whatever the JAX precision setting), a JAX
    array gives JAX arrays (jit-able and differentiable).

    **Arguments:**

    - `x`: signal, any shape, time along `axis`.
    - `sample_rate`: Hz.
    - `axis`: the time axis.

    **Returns:** frequencies (Hz, shape `(N//2 + 1,)`) and amplitudes (units of `x`, the shape
    of `x` with `N//2 + 1` along `axis`).
    """
    xp = np if isinstance(x, np.ndarray) else jnp
    x = xp.moveaxis(xp.asarray(x), axis, -1)
    n = x.shape[-1]
    X = xp.fft.rfft(x - xp.mean(x, axis=-1, keepdims=True), axis=-1)
    amp = xp.abs(X) * (2.0 / n)
    amp = xp.concatenate([xp.abs(X[..., :1]) / n, amp[..., 1:]], axis=-1)
    f = np.fft.rfftfreq(n, 1.0 / sample_rate)
    return (f if xp is np else jnp.asarray(f)), xp.moveaxis(amp, -1, axis)


#: mesh harmonics that the figures show and label by default (k f_m, k = 1..3: the stiffness
#: amplitudes of the summary go up to 3 f_m)
LABELLED_HARMONICS = 3

#: highest mesh harmonic whose alias image the peak picker looks for
ALIAS_HARMONICS = 10


class JaxgearWarning(UserWarning):
    """Base class of the warnings jaxgear issues."""


class SampleRateWarning(JaxgearWarning):
    """The sampling rate cannot represent a mesh harmonic that the spectra label."""


def check_sample_rate(sample_rate: float, f_mesh: float,
                      n_harmonics: int = LABELLED_HARMONICS) -> bool:
    """Warn (:class:`SampleRateWarning`, one line) if `n_harmonics` f_m lies at or above Nyquist.

    **Arguments:**

    - `sample_rate`: Hz; `f_mesh`: mesh frequency, Hz.
    - `n_harmonics`: the highest mesh harmonic that must be resolved.

    **Returns:** True if the rate is high enough, False (after warning) if not.
    """
    f_top = n_harmonics * f_mesh
    if 0.5 * sample_rate > f_top:
        return True
    warnings.warn(
        f"sample rate {sample_rate:g} Hz is too low for the spectra: its Nyquist frequency "
        f"{0.5 * sample_rate:g} Hz is not above {n_harmonics} f_m = {f_top:g} Hz, so lines at "
        f"and above it fold onto lower frequencies; set settings.sample_rate_Hz (--sample-rate) "
        f"above {2 * f_top:g} Hz", SampleRateWarning, stacklevel=2)
    return False


def alias_frequency(f: float, sample_rate: float) -> float:
    """Where a sinusoid of frequency `f` (Hz) appears in a spectrum sampled at `sample_rate`."""
    r = math.fmod(f, sample_rate)
    return min(r, sample_rate - r)


def label_frequency(f: float, f_mesh: float, f_shaft1: float, f_shaft2: float, tol: float = 0.1,
                    *, resolution: float = 0.0, max_harmonic: int = 10) -> str:
    """Label `f` as a combination `k f_m ± j f_s1 ± l f_s2` (small integers), or '' if none.

    Tries k = 0..`max_harmonic` mesh harmonics with up to ±3 sidebands of either shaft frequency;
    the label with the smallest mismatch wins if the mismatch is below `tol` × the smaller shaft
    frequency or half the frequency `resolution`, whichever is larger.

    With a `resolution` (Hz, the bin width 1/T of the spectrum the line comes from), sidebands
    the spectrum cannot resolve are not used: a shaft frequency below the resolution, or a
    sideband offset `|j f_s1 + l f_s2|` from its carrier below it, never appears in a label.
    """
    usable = [fs if fs >= resolution else 0.0 for fs in (f_shaft1, f_shaft2)]
    best, best_err = "", max(tol * min(f_shaft1, f_shaft2), 0.5 * resolution)
    for k in range(max_harmonic + 1):
        for j in range(-3, 4):
            for lsb in range(-3, 4):
                if k == 0 and (j < 0 or lsb < 0 or (j == 0 and lsb == 0)):
                    continue
                if (j and not usable[0]) or (lsb and not usable[1]):
                    continue
                offset = j * f_shaft1 + lsb * f_shaft2
                if (j or lsb) and abs(offset) < max(resolution, 1e-12):
                    continue
                fc = k * f_mesh + offset
                err = abs(f - fc)
                if err < best_err:
                    parts = []
                    if k:
                        parts.append(f"{k if k > 1 else ''}fm")
                    for c, name in ((j, "fs1"), (lsb, "fs2")):
                        if c:
                            sign = "+" if c > 0 else "-"
                            mag = abs(c)
                            parts.append(f"{sign}{mag if mag > 1 else ''}{name}")
                    lab = "".join(parts).lstrip("+")
                    best, best_err = lab, err
    return best


class SpectralPeak(NamedTuple):
    """A line picked from an amplitude spectrum.

    - `index`: bin index; `frequency`: Hz; `amplitude`: units of the signal.
    - `label`: `"fm"`, `"2fm-fs1"`, ... (:func:`label_frequency`), `"alias of 5fm"` for the
      fold-over image of a mesh harmonic above Nyquist, or '' if unexplained.
    - `aliased`: True for an alias image (never a physical line).
    """

    index: int
    frequency: float
    amplitude: float
    label: str
    aliased: bool


def spectral_peaks(
    f,
    amp,
    *,
    sample_rate: float,
    f_mesh: float,
    f_shaft1: float,
    f_shaft2: float,
    n_peaks: int = 4,
    f_max: float | None = None,
    rel_height: float = 1e-3,
    max_harmonic: int = 10,
) -> list[SpectralPeak]:
    """The `n_peaks` largest lines of a one-sided amplitude spectrum, labelled (NumPy, not jit).

    Local maxima are found with `scipy.signal.find_peaks` (DC excluded) below `f_max` (default:
    Nyquist), largest first, down to `rel_height` × the largest. Each is labelled by
    :func:`label_frequency` with the spectrum's bin width as resolution (so unresolved sidebands
    get no label). A line within half a bin of the alias image of a mesh harmonic above Nyquist
    (k f_m, k ≤ :data:`ALIAS_HARMONICS`) is marked `aliased` and labelled "alias of k fm",
    never as a physical combination.

    **Arguments:**

    - `f`, `amp`: the spectrum (:func:`amplitude_spectrum`), shapes `(F,)`.
    - `sample_rate`: Hz, of the signal the spectrum came from.
    - `f_mesh`, `f_shaft1`, `f_shaft2`: Hz, for the labels.
    - `n_peaks`: at most this many lines.
    - `f_max`: upper end of the band searched, Hz.
    - `rel_height`: smallest line kept, relative to the largest in the band.
    - `max_harmonic`: highest mesh harmonic used in labels.

    **Returns:** a list of :class:`SpectralPeak`, largest first.
    """
    from scipy.signal import find_peaks

    f = np.asarray(f, dtype=float)
    amp = np.asarray(amp, dtype=float)
    if f.shape != amp.shape or f.ndim != 1:
        raise ValueError(f"spectral_peaks: f and amp must be 1-D of one shape, got {f.shape} "
                         f"and {amp.shape}")
    if f.shape[0] < 3:
        return []
    df = float(f[1] - f[0])
    nyq = 0.5 * sample_rate
    top = nyq if f_max is None else min(f_max, nyq)
    # the band only, padded with zeros so that lines in its first and last bins count as
    # maxima too (DC excluded)
    n_band = int(np.searchsorted(f, top + 1e-9 * max(top, 1.0), side="right"))
    idx, _ = find_peaks(np.concatenate([[0.0], amp[1:n_band], [0.0]]))
    idx = idx[(idx >= 1) & (idx < n_band)]
    idx = idx[amp[idx] > 0.0]
    if idx.size == 0:
        return []
    idx = idx[np.argsort(-amp[idx], kind="stable")]
    keep = idx[amp[idx] >= rel_height * amp[idx[0]]][:n_peaks]
    images = [(k, alias_frequency(k * f_mesh, sample_rate))
              for k in range(1, ALIAS_HARMONICS + 1) if k * f_mesh >= nyq]
    out = []
    for i in keep:
        fi = float(f[i])
        alias = [k for k, fa in images if abs(fi - fa) <= 0.5 * df]
        if alias:
            lab = f"alias of {alias[0] if alias[0] > 1 else ''}fm"
        else:
            lab = label_frequency(fi, f_mesh, f_shaft1, f_shaft2, resolution=df,
                                  max_harmonic=max_harmonic)
        out.append(SpectralPeak(int(i), fi, float(amp[i]), lab, bool(alias)))
    return out


def _stats(name: str) -> list[str]:
    return [f"{name}_mean", f"{name}_rms", f"{name}_std"]


def summary_names(n_bearings: int = 4, *, mesh_names: tuple[str, ...] = (),
                  bearing_names: tuple[str, ...] = ()) -> tuple[str, ...]:
    r"""The summary metric names of a model with `n_bearings` bearings, in summary.csv order.

    Per-bearing metrics come first, for bearings 1 … `n_bearings` in the model's (the case's)
    bearing order: `bearing{i}_{x,y,z,radial}_mean` for every bearing, then every
    `bearing{i}_angle_deg`, then every `bearing{i}_radial_p2p`; then the mesh, displacement
    and casing metrics, which do not depend on the bearings. Definitions and units:
    docs/outputs.md. `summary_names(4)` is :data:`SUMMARY_NAMES`.

    **Arguments:**

    - `n_bearings`: number of bearings, ≥ 1.
    - `mesh_names`: the meshes of a gear train (docs/gear-trains.md): after the names above,
      every mesh metric once per mesh, `mesh_<name>_<metric>` with the metric's leading
      `mesh_` dropped (`mesh_stage1_dte_rms`, `mesh_stage1_force_normal_mean`); the names
      above stay those of the first mesh.
    - `bearing_names`: the bearings of a gear train, in bearing order (`()`, or one name per
      bearing): after the per-mesh names, every per-bearing metric once per bearing, named
      by bearing, `bearing_<name>_<metric>` (`bearing_idler_front_radial_mean`,
      `bearing_idler_front_angle_deg`); the numbered names above stay.

    **Returns:** the names, a tuple of str.
    """
    if isinstance(n_bearings, bool) or not isinstance(n_bearings, int | np.integer) \
            or n_bearings < 1:
        raise ValueError(f"summary_names: n_bearings={n_bearings!r} must be an integer >= 1")
    bearing_names = tuple(bearing_names)
    if bearing_names and len(bearing_names) != n_bearings:
        raise ValueError(f"summary_names: bearing_names has {len(bearing_names)} names for "
                         f"n_bearings={n_bearings}")
    b = range(1, int(n_bearings) + 1)
    return tuple(
        [f"bearing{i}_{c}_mean" for i in b for c in ("x", "y", "z", "radial")]
        + [f"bearing{i}_angle_deg" for i in b]
        + [f"bearing{i}_radial_p2p" for i in b]
        + list(_OTHER_NAMES)
        + [per_mesh_name(m, n) for m in mesh_names for n in MESH_METRIC_NAMES]
        + [_per_bearing(nm, n) for nm in bearing_names for n in BEARING_METRIC_NAMES]
    )


#: the per-bearing metrics of one bearing, `<metric>` of `bearing{i}_<metric>` and of a gear
#: train's `bearing_<name>_<metric>`
BEARING_METRIC_NAMES: tuple[str, ...] = ("x_mean", "y_mean", "z_mean", "radial_mean",
                                         "angle_deg", "radial_p2p")


def _per_bearing(bearing: str, metric: str) -> str:
    """The by-name summary name of per-bearing metric `metric` (`radial_mean`):
    `bearing_<bearing>_radial_mean`."""
    return f"bearing_{bearing}_{metric}"


def bearing_names_of(names) -> tuple[str, ...]:
    """The bearing names of a gear train's summary (a dict or a sequence of summary metric
    names): the `<name>` of every `bearing_<name>_x_mean`, in order; `()` for a two-shaft one."""
    return tuple(m.group(1) for n in names if (m := _BEARING_NAMED_X.fullmatch(str(n))))


_BEARING_NAMED_X = re.compile(r"bearing_(.+)_x_mean")


def model_bearing_names(model) -> tuple[str, ...]:
    """The names under which `model`'s summary names its bearings: every bearing's name for a
    gear train (a model with `mesh_names`, docs/gear-trains.md#outputs), `()` for a two-shaft
    model (numbered names only)."""
    if not getattr(model, "mesh_names", ()):
        return ()
    return tuple(b.name for b in model.bearings)


def model_summary_names(model) -> tuple[str, ...]:
    """The summary names of `model`'s responses (:func:`summary_names` with its number of
    bearings, its mesh names and, for a gear train, its bearing names)."""
    return summary_names(len(model.bearings), mesh_names=tuple(model.mesh_names),
                         bearing_names=model_bearing_names(model))


#: the life metrics of one rolling-element bearing, `<metric>` of `bearing{i}_<metric>`
#: (`jaxgear.life_metrics`; docs/outputs.md#bearing-life-metrics): ISO 281 life (h), life from
#: the element loads (h), largest element contact stress (Pa). A summary holds them only for
#: rolling bearings, after the :func:`summary_names`.
LIFE_METRIC_NAMES: tuple[str, ...] = ("L10h", "L10r", "contact_stress_max")

_LIFE_NAME = re.compile(r"bearing([1-9][0-9]*)_(" + "|".join(LIFE_METRIC_NAMES) + ")")


def life_names_of(names) -> tuple[str, ...]:
    """The life-metric names (`bearing{i}_L10h`, `bearing{i}_L10r`,
    `bearing{i}_contact_stress_max`) of a summary (a dict or a sequence of summary metric
    names), in summary.csv order: by bearing number, then :data:`LIFE_METRIC_NAMES`."""
    found = {(int(m.group(1)), LIFE_METRIC_NAMES.index(m.group(2))): str(n)
             for n in names if (m := _LIFE_NAME.fullmatch(str(n)))}
    return tuple(found[k] for k in sorted(found))


def n_bearings_of(names) -> int:
    """The number of bearings of a summary (a dict or a sequence of summary metric names).

    **Returns:** the largest `i` of the `bearing{i}_x_mean` names present, 0 if none.
    """
    found = [int(m.group(1)) for n in names if (m := _BEARING_X_MEAN.fullmatch(str(n)))]
    return max(found, default=0)


_BEARING_X_MEAN = re.compile(r"bearing([1-9][0-9]*)_x_mean")


def mesh_names_of(names) -> tuple[str, ...]:
    """The mesh names of a gear train's summary (a dict or a sequence of summary metric
    names): the `<name>` of every `mesh_<name>_dte_rms`, in order; `()` for a two-shaft one."""
    return tuple(m.group(1) for n in names if (m := _MESH_DTE_RMS.fullmatch(str(n))))


_MESH_DTE_RMS = re.compile(r"mesh_(.+)_dte_rms")

#: the names that do not depend on the bearings, in order (after the per-bearing ones)
_OTHER_NAMES: tuple[str, ...] = tuple(
    _stats("center_distance_offset")
    + [
        "mesh_stiffness_mean",
        "mesh_stiffness_fm_amp",
        "mesh_stiffness_2fm_amp",
        "mesh_stiffness_3fm_amp",
    ]
    + _stats("dte")
    + ["dte_fm_amp", "backlash_mean"]
    + [n for c in ("normal", "tangential", "radial", "axial") for n in _stats(f"mesh_force_{c}")]
    + ["mesh_force_radial_p2p", "mesh_force_axial_p2p"]
    + _stats("contact_stress")
    + [
        "contact_stress_fm_amp",
        "input_disp_x_mean",
        "input_disp_x_p2p",
        "output_disp_x_mean",
        "output_disp_x_p2p",
    ]
    + _stats("casing_accel_x")
)

#: The summary metric names of a four-bearing model (both built-in cases), in the column
#: order of summary.csv (definitions and units: docs/outputs.md); :func:`summary_names` gives
#: them for any number of bearings. `*_mean`: time mean over the window; `*_rms`: plain root
#: mean square $\sqrt{\overline{x^2}}$; `*_std`: standard deviation about the mean, so that
#: $\mathrm{rms}^2 = \mathrm{mean}^2 + \mathrm{std}^2$; `*_p2p`: max − min; `*_fm_amp` etc.:
#: amplitude of the line at f_m, 2 f_m, 3 f_m.
SUMMARY_NAMES: tuple[str, ...] = summary_names(4)

#: names whose meaning changed or that were renamed when `*_rms` became the plain RMS
#: everywhere: old name (RMS about the mean) -> new name
RENAMED: dict[str, str] = {
    "dte_rms": "dte_std",
    "mesh_force_radial_rms": "mesh_force_radial_std",
    "mesh_force_axial_rms": "mesh_force_axial_std",
    "mesh_force_tangential_rms": "mesh_force_tangential_std",
    "contact_stress_rms": "contact_stress_std",
    "casing_accel_x_rms": "casing_accel_x_std",
}


#: the mesh metrics among the summary names (per mesh of a gear train: `mesh_<name>_...`)
MESH_METRIC_NAMES: tuple[str, ...] = (
    tuple(_stats("center_distance_offset"))
    + ("mesh_stiffness_mean", "mesh_stiffness_fm_amp", "mesh_stiffness_2fm_amp",
       "mesh_stiffness_3fm_amp")
    + tuple(_stats("dte")) + ("dte_fm_amp", "backlash_mean")
    + tuple(n for c in ("normal", "tangential", "radial", "axial")
            for n in _stats(f"mesh_force_{c}"))
    + ("mesh_force_radial_p2p", "mesh_force_axial_p2p")
    + tuple(_stats("contact_stress")) + ("contact_stress_fm_amp",)
)


def per_mesh_name(mesh: str, name: str) -> str:
    """The per-mesh name of mesh metric `name`: `mesh_<mesh>_dte_rms`, `mesh_<mesh>_force_normal_mean`."""
    return f"mesh_{mesh}_{name.removeprefix('mesh_')}"


def _mesh_metrics(out: dict, m: dict, ts, f_m) -> None:
    """The mesh metrics (:data:`MESH_METRIC_NAMES`) of the mesh outputs `m` into `out`."""

    def stats(name, x):
        out[f"{name}_mean"] = mean(x)
        out[f"{name}_rms"] = rms(x)
        out[f"{name}_std"] = std(x)

    stats("center_distance_offset", m["center_distance_offset"])
    k = m["stiffness"]
    out["mesh_stiffness_mean"] = mean(k)
    for h, name in ((1, "fm"), (2, "2fm"), (3, "3fm")):
        out[f"mesh_stiffness_{name}_amp"] = amplitude_at(k, ts, h * f_m)
    dte = m["dte"]
    stats("dte", dte)
    out["dte_fm_amp"] = amplitude_at(dte, ts, f_m)
    out["backlash_mean"] = mean(m["backlash"])
    for comp in ("normal", "tangential", "radial", "axial"):
        stats(f"mesh_force_{comp}", m[f"force_{comp}"])
    out["mesh_force_radial_p2p"] = peak_to_peak(m["force_radial"])
    out["mesh_force_axial_p2p"] = peak_to_peak(m["force_axial"])
    sh = m["contact_stress"]
    stats("contact_stress", sh)
    out["contact_stress_fm_amp"] = amplitude_at(sh, ts, f_m)


def summarize(res: Response, model: Gearbox | None = None, *,
              bearing_names: Sequence[str] | None = None) -> dict[str, Float[Array, ""]]:
    r"""The summary metrics (:func:`summary_names`, SI units) of one response, as JAX scalars.

    Conventions, the same for every quantity: `*_mean` is the time mean over the window,
    `*_rms` the plain RMS $\sqrt{\overline{x^2}}$, `*_std` the standard deviation about the mean
    ($\mathrm{rms}^2 = \mathrm{mean}^2 + \mathrm{std}^2$), `*_p2p` max − min, `*_fm_amp` the
    amplitude of the line at f_m (by projection, leakage-free over the whole-period window).
    There is one set of `bearing{i}_*` metrics per bearing, i = 1 … n in the model's bearing
    order (`summary_names(n)`; :data:`SUMMARY_NAMES` for the four-bearing built-in cases).
    `bearing{i}_angle_deg` is the angle of the mean radial load vector (atan2 of the mean y and
    x components, degrees). `dte` is the relative displacement of the two flanks along the
    flank normal; in drive-flank contact it is $e + b + \Delta_m$, so its mean includes the
    backlash half gap $b$ (docs/outputs.md). `casing_accel_x_*` is the x acceleration of the
    casing measurement node relative to the body frame (m/s²).

    **Arguments:**

    - `res`: a :class:`jaxgear.Response` (not batched; vmap for batches).
    - `model`: the :class:`jaxgear.Gearbox` of `res` (optional): with it, the life metrics of
      its rolling-element bearings follow the summary names (`bearing{i}_L10h`,
      `bearing{i}_L10r`, `bearing{i}_contact_stress_max`; `jaxgear.life_metrics`,
      docs/bearings.md#life). Linear bearings have none. For a gear train it also names
      the by-name bearing metrics (below), the life metrics included
      (`bearing_<name>_L10h`, `bearing_<name>_L10r`, `bearing_<name>_contact_stress_max`,
      after the numbered ones).
    - `bearing_names`: the bearing names of a gear train's response, in bearing order: then
      the per-bearing metrics come a second time, named by bearing,
      `bearing_<name>_radial_mean` etc. (:func:`summary_names`, docs/gear-trains.md#outputs).
      Default: `res.bearing_names` where the response carries them, else those of `model`
      (:func:`model_bearing_names`), else none.

    **Returns:** dict name -> scalar in the order of `summary_names(n)` (then the life
    metrics), SI units (angles in degrees, lives in hours).
    """
    out: dict[str, Array] = {}
    n_b = res.bearing_loads.shape[-2]
    ts = res.ts
    f_m = res.f_mesh

    def stats(name, x):
        out[f"{name}_mean"] = mean(x)
        out[f"{name}_rms"] = rms(x)
        out[f"{name}_std"] = std(x)

    for i in range(1, n_b + 1):
        c = bearing_load_components(res.bearing_loads[:, i - 1, :])
        mx, my = jnp.mean(c["x"]), jnp.mean(c["y"])
        out[f"bearing{i}_x_mean"] = mx
        out[f"bearing{i}_y_mean"] = my
        out[f"bearing{i}_z_mean"] = jnp.mean(c["z"])
        out[f"bearing{i}_radial_mean"] = jnp.mean(c["radial"])
        out[f"bearing{i}_angle_deg"] = jnp.rad2deg(jnp.arctan2(my, mx))
        out[f"bearing{i}_radial_p2p"] = peak_to_peak(c["radial"])
    _mesh_metrics(out, res.mesh, ts, f_m)
    out["input_disp_x_mean"] = mean(res.input_disp[:, 0])
    out["input_disp_x_p2p"] = peak_to_peak(res.input_disp[:, 0])
    out["output_disp_x_mean"] = mean(res.output_disp[:, 0])
    out["output_disp_x_p2p"] = peak_to_peak(res.output_disp[:, 0])
    stats("casing_accel_x", res.accel_measurement[:, 0])
    # a gear train: the same mesh metrics once per mesh, named by mesh (the unprefixed names
    # above stay those of its first mesh)
    names = tuple(getattr(res, "mesh_names", ()))
    if names:
        meshes = (res.mesh, *(res.extra_meshes or ()))
        for name, mk, fk in zip(names, meshes, res.mesh_frequencies):
            one: dict[str, Array] = {}
            _mesh_metrics(one, mk, ts, fk)
            out.update({per_mesh_name(name, n): v for n, v in one.items()})
    if bearing_names is None:
        bearing_names = tuple(getattr(res, "bearing_names", ()) or ())
        if not bearing_names and model is not None:
            bearing_names = model_bearing_names(model)
    bearing_names = tuple(bearing_names)
    for i, bn in enumerate(bearing_names, start=1):
        out.update({_per_bearing(bn, n): out[f"bearing{i}_{n}"] for n in BEARING_METRIC_NAMES})
    summary = {n: out[n] for n in summary_names(n_b, mesh_names=names,
                                                bearing_names=bearing_names)}
    if model is not None:
        from .life import life_metrics

        life = life_metrics(model, res)
        summary.update(life)
        # a gear train: the life metrics once more by bearing name (bearing_<name>_L10h, ...)
        for i, bn in enumerate(bearing_names, start=1):
            summary.update({_per_bearing(bn, k.removeprefix(f"bearing{i}_")): v
                            for k, v in life.items() if k.startswith(f"bearing{i}_")})
    return summary
