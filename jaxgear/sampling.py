r"""Distributions, sampling and statistics of uncertainty studies (docs/scale-out.md).

Pre- and post-processing only (NumPy/SciPy, never inside a jitted solve):

- distributions of a scalar parameter: :class:`Uniform`, :class:`Normal`,
  :class:`TruncatedNormal`, :class:`LogNormal`, :class:`Triangular` — validated at
  construction, each with its support and its inverse CDF;
- :func:`sample`: plain Monte Carlo or Latin-hypercube samples (`scipy.stats.qmc`) mapped
  through each inverse CDF, $x_i = F_i^{-1}(u_i)$; reproducible from a seed;
- :func:`describe`: mean, standard deviation, min/max and quantiles of a metric over the
  successful cases;
- :func:`sensitivity_ranking`: a first-order ranking of the parameters for one metric.

**Sensitivity measure.** The ranking uses *Spearman rank correlation* $\rho_S(p_j, y)$ between
each parameter and the metric: it measures any monotone first-order effect, is insensitive to
the units and to outliers, and needs no more samples than the study already has. The
*standardised regression coefficients* $\mathrm{SRC}_j = \beta_j\,\sigma_{p_j}/\sigma_y$ of a
linear least-squares fit $y \approx \beta_0 + \sum_j \beta_j p_j$ are reported next to it,
together with the fit's $R^2$: for independent inputs $\sum_j \mathrm{SRC}_j^2 \approx R^2$
and $\mathrm{SRC}_j^2$ is the share of the variance explained by $p_j$ alone. When $R^2$ is far
below 1 the response is non-linear or interaction-dominated and the first-order ranking only
tells which parameters matter monotonically.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "DISTRIBUTIONS",
    "Distribution",
    "LogNormal",
    "Normal",
    "Triangular",
    "TruncatedNormal",
    "Uniform",
    "describe",
    "distribution_from_dict",
    "sample",
    "sensitivity_ranking",
]


def _num(obj, name: str, v, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
            or not math.isfinite(float(v)):
        raise ValueError(f"{type(obj).__name__}.{name} = {v!r}: must be a finite number")
    if positive and not float(v) > 0:
        raise ValueError(f"{type(obj).__name__}.{name} = {v!r}: must be > 0")
    object.__setattr__(obj, name, float(v))  # TOML gives ints: keep every field a float
    return float(v)


class Distribution:
    """A distribution of one scalar parameter (abstract). Subclasses are frozen dataclasses.

    **Methods:** `ppf(u)` (inverse CDF, `u` in (0, 1)), `support()` → `(low, high)` (possibly
    infinite), `frozen()` (the `scipy.stats` frozen distribution).
    """

    def frozen(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def support(self) -> tuple[float, float]:
        lo, hi = self.frozen().support()
        return float(lo), float(hi)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.frozen().ppf(u), dtype=float)

    def scaled(self, factor: float) -> Distribution:
        """The same distribution for the parameter times `factor` > 0 (unit conversion)."""
        kw = {f.name: getattr(self, f.name) * (factor if f.name not in _SHAPE_FIELDS else 1.0)
              for f in dataclasses.fields(self)}
        return type(self)(**kw)


_SHAPE_FIELDS = {"sigma"}  # dimensionless fields left alone by `scaled`


@dataclasses.dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on `[low, high]` (`low < high`)."""

    low: float | int
    high: float | int

    def __post_init__(self):
        lo, hi = _num(self, "low", self.low), _num(self, "high", self.high)
        if not lo < hi:
            raise ValueError(f"Uniform: low={lo!r} >= high={hi!r}: the range is empty or inverted")

    def frozen(self):
        from scipy import stats

        return stats.uniform(self.low, self.high - self.low)


@dataclasses.dataclass(frozen=True)
class Normal(Distribution):
    """Normal with mean `mean` and standard deviation `std` > 0 (unbounded support)."""

    mean: float | int
    std: float | int

    def __post_init__(self):
        _num(self, "mean", self.mean)
        _num(self, "std", self.std, positive=True)

    def frozen(self):
        from scipy import stats

        return stats.norm(self.mean, self.std)


@dataclasses.dataclass(frozen=True)
class TruncatedNormal(Distribution):
    """Normal(`mean`, `std`) truncated to `[low, high]` (`low < high`)."""

    mean: float | int
    std: float | int
    low: float | int
    high: float | int

    def __post_init__(self):
        _num(self, "mean", self.mean)
        _num(self, "std", self.std, positive=True)
        lo, hi = _num(self, "low", self.low), _num(self, "high", self.high)
        if not lo < hi:
            raise ValueError(f"TruncatedNormal: low={lo!r} >= high={hi!r}: the range is empty "
                             "or inverted")

    def frozen(self):
        from scipy import stats

        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        return stats.truncnorm(a, b, loc=self.mean, scale=self.std)


@dataclasses.dataclass(frozen=True)
class LogNormal(Distribution):
    """Log-normal: `log(x)` is Normal(`log(median)`, `sigma`); support `(0, inf)`."""

    median: float | int
    sigma: float | int

    def __post_init__(self):
        _num(self, "median", self.median, positive=True)
        _num(self, "sigma", self.sigma, positive=True)

    def frozen(self):
        from scipy import stats

        return stats.lognorm(self.sigma, scale=self.median)


@dataclasses.dataclass(frozen=True)
class Triangular(Distribution):
    """Triangular on `[low, high]` with its peak at `mode` (`low <= mode <= high`, `low < high`)."""

    low: float | int
    mode: float | int
    high: float | int

    def __post_init__(self):
        lo, mo, hi = (_num(self, k, getattr(self, k)) for k in ("low", "mode", "high"))
        if not lo < hi:
            raise ValueError(f"Triangular: low={lo!r} >= high={hi!r}: the range is empty or "
                             "inverted")
        if not lo <= mo <= hi:
            raise ValueError(f"Triangular: mode={mo!r} must lie in [low, high] = [{lo}, {hi}]")

    def frozen(self):
        from scipy import stats

        return stats.triang((self.mode - self.low) / (self.high - self.low), loc=self.low,
                            scale=self.high - self.low)


#: distribution names of study specifications (`distribution = "..."`)
DISTRIBUTIONS: dict[str, type[Distribution]] = {
    "uniform": Uniform,
    "normal": Normal,
    "truncnormal": TruncatedNormal,
    "lognormal": LogNormal,
    "triangular": Triangular,
}


def distribution_from_dict(d: Mapping, *, where: str = "parameter") -> Distribution:
    """A distribution from a spec table: `{"distribution": "uniform", "low": 1, "high": 2}`.

    **Raises:** `ValueError` naming `where` and the offending key or value.
    """
    kind = d.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise ValueError(f"{where}.distribution = {kind!r}: expected one of "
                         f"{sorted(DISTRIBUTIONS)}")
    cls = DISTRIBUTIONS[kind]
    names = [f.name for f in dataclasses.fields(cls)]
    kw = {k: v for k, v in d.items() if k in names}
    missing = [k for k in names if k not in kw]
    if missing:
        raise ValueError(f"{where}: a {kind} distribution needs {names}; missing {missing}")
    try:
        return cls(**kw)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def sample(
    distributions: Mapping[str, Distribution],
    n: int,
    *,
    method: str = "lhs",
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Draw `n` samples of independent parameters.

    **Arguments:**

    - `distributions`: parameter name → :class:`Distribution` (the order of the mapping fixes
      the columns of the Latin hypercube).
    - `n`: number of samples, ≥ 1.
    - `method`: `"lhs"` (Latin hypercube, `scipy.stats.qmc.LatinHypercube`: each parameter's
      range is cut into `n` equally likely strata, one sample in each) or `"random"` (plain
      Monte Carlo).
    - `seed`: seed of the generator (the same seed gives the same samples).

    **Returns:** dict name → `(n,)` float array.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"sample: n={n!r} must be an integer >= 1")
    names = list(distributions)
    d = len(names)
    if d == 0:
        raise ValueError("sample: no parameters to sample")
    if method == "lhs":
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed)).random(int(n))
    elif method == "random":
        u = np.random.default_rng(seed).random((int(n), d))
    else:
        raise ValueError(f"sample: method={method!r}: expected 'lhs' or 'random'")
    u = np.clip(u, 1e-12, 1.0 - 1e-12)  # keep ppf finite for unbounded supports
    return {k: distributions[k].ppf(u[:, j]) for j, k in enumerate(names)}


def describe(values: np.ndarray, *, quantiles: Sequence[float] = (0.05, 0.5, 0.95)) -> dict:
    """Statistics of one metric over the cases (non-finite values, i.e. failed cases, dropped).

    **Returns:** dict with `n` (finite cases), `mean`, `std` (ddof 1), `min`, `max` and
    `q<percent>` for each quantile (e.g. `q5`, `q50`, `q95`; linear interpolation).
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    v = v[np.isfinite(v)]
    out: dict = {"n": int(v.size)}
    nan = float("nan")
    out["mean"] = float(np.mean(v)) if v.size else nan
    out["std"] = float(np.std(v, ddof=1)) if v.size > 1 else nan
    out["min"] = float(np.min(v)) if v.size else nan
    out["max"] = float(np.max(v)) if v.size else nan
    for q in quantiles:
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"describe: quantile {q!r} must be in [0, 1]")
        out[f"q{100 * q:g}"] = float(np.quantile(v, q)) if v.size else nan
    return out


def _ranks(x: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return rankdata(x)


def sensitivity_ranking(params: Mapping[str, np.ndarray], y: np.ndarray) -> list[dict]:
    """First-order sensitivity of one metric to each parameter (module docstring).

    **Arguments:**

    - `params`: parameter name → `(n,)` sampled values.
    - `y`: the metric, `(n,)` (non-finite entries — failed cases — are dropped).

    **Returns:** a list of dicts `{"parameter", "spearman", "src", "r2"}` sorted by
    decreasing |Spearman ρ| (`r2` is the same for every entry: the linear fit's R²).
    Constant parameters or metrics give ρ = SRC = 0.
    """
    y = np.asarray(y, dtype=float).reshape(-1)
    names = list(params)
    X = np.stack([np.asarray(params[k], dtype=float).reshape(-1) for k in names], axis=1)
    ok = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    X, y = X[ok], y[ok]
    n = y.size
    rho = np.zeros(len(names))
    src = np.zeros(len(names))
    r2 = float("nan")
    if n >= 3 and np.std(y) > 0:
        ry = _ranks(y)
        for j in range(len(names)):
            if np.std(X[:, j]) > 0:
                rho[j] = float(np.corrcoef(_ranks(X[:, j]), ry)[0, 1])
        sx = np.std(X, axis=0)
        live = sx > 0
        # standardise first: parameters span many decades (1e-6 m, 1e9 N/m), and a least-squares
        # fit in raw units would drop the small columns as numerically zero
        Z = (X[:, live] - np.mean(X[:, live], axis=0)) / sx[live]
        zy = (y - np.mean(y)) / np.std(y)
        A = np.concatenate([np.ones((n, 1)), Z], axis=1)
        beta, *_ = np.linalg.lstsq(A, zy, rcond=None)
        src[live] = beta[1:]
        resid = zy - A @ beta
        r2 = float(1.0 - np.sum(resid**2) / np.sum((zy - np.mean(zy)) ** 2))
    out = [{"parameter": k, "spearman": float(rho[j]), "src": float(src[j]), "r2": r2}
           for j, k in enumerate(names)]
    return sorted(out, key=lambda r: -abs(r["spearman"]))
