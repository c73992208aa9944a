"""Metrics (MODEL.md §7): amplitudes by projection, spectra, rms / p2p, frequency labels."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.metrics import (
    JaxgearWarning,
    SampleRateWarning,
    alias_frequency,
    amplitude_at,
    amplitude_spectrum,
    check_sample_rate,
    label_frequency,
    mean,
    peak_to_peak,
    rms,
    sample_rate_of,
    spectral_peaks,
)

F_M, F_1 = 575.0, 25.0
F_2 = F_1 * 23 / 57


def _signal(n_periods=6, fs=25600.0):
    """Offset + f_m (amp 2) + 2 f_m (amp 0.5) + 3 f_m (amp 0.1) over whole mesh periods."""
    n = int(round(n_periods / F_M * fs))
    fs = n * F_M / n_periods  # exact whole periods
    ts = 0.005 + np.arange(n) / fs
    x = (3.0 + 2.0 * np.cos(2 * np.pi * F_M * ts + 0.3) + 0.5 * np.sin(2 * np.pi * 2 * F_M * ts)
         + 0.1 * np.cos(2 * np.pi * 3 * F_M * ts - 1.0))
    return jnp.asarray(ts), jnp.asarray(x), fs


def test_amplitude_at_sum_of_sinusoids_whole_periods():
    ts, x, _ = _signal()
    for f, a in ((F_M, 2.0), (2 * F_M, 0.5), (3 * F_M, 0.1)):
        assert abs(float(amplitude_at(x, ts, f)) - a) < 1e-10
    assert float(amplitude_at(x, ts, 4 * F_M)) < 1e-10
    # jit-able and differentiable in the signal: d amp/d x is finite
    g = jax.grad(lambda x: amplitude_at(x, ts, F_M))(x)
    assert np.all(np.isfinite(np.asarray(g)))


def test_amplitude_spectrum_line_heights_and_grid():
    ts, x, fs = _signal()
    f, A = amplitude_spectrum(x, fs)
    f, A = np.asarray(f), np.asarray(A)
    n = x.shape[0]
    np.testing.assert_allclose(f[1] - f[0], fs / n, rtol=1e-12)
    for h, a in ((1, 2.0), (2, 0.5), (3, 0.1)):
        i = int(np.argmin(np.abs(f - h * F_M)))
        assert abs(f[i] - h * F_M) < 1e-9 * F_M
        assert abs(A[i] - a) < 1e-10
    # mean removed, and nothing else in the spectrum
    assert A[0] < 1e-12
    others = np.ones_like(A, dtype=bool)
    for h in (1, 2, 3):
        others[int(np.argmin(np.abs(f - h * F_M)))] = False
    assert np.max(A[others]) < 1e-10


def test_rms_peak_to_peak_mean():
    ts, _, _ = _signal()
    x = 1.5 + 2.0 * jnp.sin(2 * jnp.pi * F_M * ts)
    np.testing.assert_allclose(float(rms(x, about_mean=True)), 2.0 / np.sqrt(2.0), rtol=1e-12)
    np.testing.assert_allclose(float(rms(x)), np.sqrt(1.5**2 + 2.0), rtol=1e-12)
    np.testing.assert_allclose(float(mean(x)), 1.5, rtol=1e-12)
    assert float(peak_to_peak(jnp.array([1.0, -2.0, 5.0, 0.5]))) == 7.0
    assert float(rms(jnp.full(10, -3.0))) == pytest.approx(3.0, rel=1e-14)


@pytest.mark.parametrize(
    ("f", "label"),
    [
        (F_M, "fm"),
        (2 * F_M, "2fm"),
        (3 * F_M + 1e-3, "3fm"),
        (F_M + F_1, "fm+fs1"),
        (F_M - F_2, "fm-fs2"),
        (2 * F_M - 2 * F_1, "2fm-2fs1"),
        (F_1, "fs1"),
        (2 * F_2, "2fs2"),
        (333.0, ""),
    ],
)
def test_label_frequency(f, label):
    assert label_frequency(f, F_M, F_1, F_2) == label


# ------------------------------------------------------------ one spectrum, one peak picker


def _lines(fs, n, comps):
    """Whole-window sum of cosines [(f, amplitude)], sampled at `fs` (n samples)."""
    ts = np.arange(n) / fs
    return ts, sum(a * np.cos(2 * np.pi * f * ts + 0.2) for f, a in comps)


def test_spectrum_numpy_in_numpy_out_and_axis():
    ts, x, fs = _signal()
    x = np.asarray(x)
    f, A = amplitude_spectrum(np.stack([x, 2 * x]), fs, axis=1)
    assert isinstance(A, np.ndarray) and A.dtype == np.float64 and A.shape == (2, f.shape[0])
    i = int(np.argmin(np.abs(f - F_M)))
    np.testing.assert_allclose(A[:, i], [2.0, 4.0], rtol=1e-12)
    f2, A2 = amplitude_spectrum(np.stack([x, 2 * x], axis=-1), fs, axis=0)
    np.testing.assert_allclose(A2.T, A, rtol=1e-12, atol=1e-12)
    assert sample_rate_of(np.asarray(ts)) == pytest.approx(fs, rel=1e-9)


def test_peaks_labelled_and_resolved_sidebands():
    # 12.5 Hz bins: f_m, 2 f_m and a sideband at f_m + f_s1 are resolved lines
    fs, n = 25600.0, 2048
    _, x = _lines(fs, n, [(F_M, 2.0), (2 * F_M, 0.5), (F_M + F_1, 0.3)])
    f, A = amplitude_spectrum(x, fs)
    peaks = spectral_peaks(f, A, sample_rate=fs, f_mesh=F_M, f_shaft1=F_1, f_shaft2=F_2)
    assert [p.label for p in peaks] == ["fm", "2fm", "fm+fs1"]
    assert [p.amplitude for p in peaks] == pytest.approx([2.0, 0.5, 0.3], rel=1e-9)
    assert not any(p.aliased for p in peaks)
    # f_max limits the band; n_peaks the count
    assert [p.label for p in spectral_peaks(f, A, sample_rate=fs, f_mesh=F_M, f_shaft1=F_1,
                                            f_shaft2=F_2, n_peaks=1, f_max=1.5 * F_M)] == ["fm"]


def test_sidebands_narrower_than_resolution_not_labelled():
    # window of 4 mesh periods: bins of 143.75 Hz, wider than both shaft frequencies
    df = F_M / 4
    assert label_frequency(F_M + F_1, F_M, F_1, F_2) == "fm+fs1"  # no resolution given
    assert label_frequency(F_M + F_1, F_M, F_1, F_2, resolution=df) == "fm"  # the carrier's bin
    assert label_frequency(F_M + 0.5 * df, F_M, F_1, F_2, resolution=df) == ""
    # a shaft frequency above the resolution but a combined offset below it is not used either
    f = F_M + F_1 - 2 * F_2  # 4.8 Hz from f_m
    assert label_frequency(f, F_M, F_1, F_2) == "fm+fs1-2fs2"
    assert label_frequency(f, F_M, F_1, F_2, resolution=8.0) == ""  # offset below 8 Hz
    assert label_frequency(F_M + F_1, F_M, F_1, F_2, resolution=8.0) == "fm+fs1"
    assert label_frequency(F_M + F_2, F_M, F_1, F_2, resolution=8.0) == "fm+fs2"
    assert label_frequency(F_M + F_2, F_M, F_1, F_2, resolution=12.0) == ""  # f_s2 < 12 Hz


def test_aliased_line_never_labelled_as_physical():
    # Nyquist 2000 Hz: a line at 4 f_m = 2300 Hz folds to 1700 Hz = 3 f_m - f_s1 exactly
    fs, n = 4000.0, 160  # 25 Hz bins, every line on a bin
    _, x = _lines(fs, n, [(F_M, 1.0), (4 * F_M, 0.7)])
    f, A = amplitude_spectrum(x, fs)
    assert label_frequency(1700.0, F_M, F_1, F_2, resolution=25.0) == "3fm-fs1"  # the trap
    peaks = spectral_peaks(f, A, sample_rate=fs, f_mesh=F_M, f_shaft1=F_1, f_shaft2=F_2)
    by_f = {p.frequency: p for p in peaks}
    assert by_f[F_M].label == "fm" and not by_f[F_M].aliased
    assert by_f[1700.0].aliased and by_f[1700.0].label == "alias of 4fm"
    assert by_f[1700.0].amplitude == pytest.approx(0.7, rel=1e-9)
    assert alias_frequency(4 * F_M, fs) == pytest.approx(1700.0)
    assert alias_frequency(F_M, fs) == pytest.approx(F_M)


def test_sample_rate_warning():
    with pytest.warns(SampleRateWarning, match=r"sample rate 3000 Hz .* 3 f_m = 1725 Hz.* above 3450 Hz"):
        assert check_sample_rate(3000.0, F_M) is False
    assert issubclass(SampleRateWarning, JaxgearWarning)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_sample_rate(3500.0, F_M) is True  # Nyquist 1750 Hz > 1725 Hz: no warning
        assert check_sample_rate(1500.0, F_M, n_harmonics=1) is True
