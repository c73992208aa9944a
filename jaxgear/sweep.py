"""Vectorised sweeps: one compiled program for a whole overload envelope (DESIGN.md).

`sweep` vmaps `simulate` + `summarize` over level-flight overloads (or over any batch of
maneuvers); `sweep_parameter` vmaps over values of any array field of the model (bearing
stiffness, a disk mass, ...). Because the vmapped program is traced once, the sweep compiles
once whatever the number of cases.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .maneuver import AbstractManeuver, LevelFlight
from .metrics import summarize
from .solve import Response, simulate, simulate_batch
from .units import G0

__all__ = ["Sweep", "sweep", "sweep_parameter"]


class Sweep(eqx.Module):
    """Results of a sweep.

    **Fields:**

    - `overload_g`: the swept overload along x, in g, shape `(n,)` (NaN-free; for a
      parameter sweep, the overload of the common maneuver repeated).
    - `summary`: dict of summary metrics (the names of `jaxgear.summarize`), each `(n,)`.
    - `responses`: the batched :class:`jaxgear.Response` (leading axis n), or None.
    - `parameter`, `parameter_name`: swept parameter values and label (parameter sweeps).
    """

    overload_g: Float[Array, " n"]
    summary: dict
    responses: Response | None
    parameter: Float[Array, " n"] | None = None
    parameter_name: str | None = eqx.field(static=True, default=None)

    def to_xarray(self, case=None):
        """The sweep as a labelled `xarray.Dataset` (dimension "overload_g"); see `jaxgear.io`.

        Give the :class:`jaxgear.Case` to carry its text (`case_toml`) and bearing names, as
        the CLI's results.nc does.
        """
        from .io import sweep_to_xarray

        return sweep_to_xarray(self, case=case)


def sweep(
    model,
    accel_g: Float[ArrayLike, " n"] | None = None,
    *,
    maneuvers: AbstractManeuver | None = None,
    keep_responses: bool = True,
    **settings,
) -> Sweep:
    """Simulate and summarise a batch of overload cases in one vmapped program.

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `accel_g`: overloads along body x, in g (level flight plus gravity), shape `(n,)`.
    - `maneuvers`: instead of `accel_g`, a batched maneuver (array fields with a leading axis),
      e.g. `eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed=s))(speeds)`.
    - `keep_responses`: keep the time histories (else only the summaries).
    - `settings`: `duration`, `transient`, `sample_rate`, ... as for :func:`jaxgear.simulate`.

    **Returns:** a :class:`Sweep`.
    """
    if (accel_g is None) == (maneuvers is None):
        raise ValueError("sweep: give exactly one of accel_g or maneuvers")
    if accel_g is not None:
        accel_g = jnp.atleast_1d(jnp.asarray(accel_g, dtype=float))
        if accel_g.ndim != 1:
            raise ValueError(f"sweep: accel_g must be 1-D, got shape {accel_g.shape}")
        maneuvers = eqx.filter_vmap(lambda a: LevelFlight(a * G0))(accel_g)

    # one ODE for the whole batch (see `jaxgear.solve.simulate_batch`), summaries vmapped
    res = simulate_batch(model, maneuvers, **settings)
    summ = eqx.filter_vmap(summarize)(res)
    ax = jax.vmap(lambda m: -m.a_eff(0.0)[0] / G0)(maneuvers) if accel_g is None else accel_g
    return Sweep(overload_g=ax if accel_g is None else accel_g, summary=summ,
                 responses=res if keep_responses else None)


def sweep_parameter(
    model,
    where: Callable,
    values: Float[ArrayLike, " n ..."],
    maneuver: AbstractManeuver,
    *,
    name: str = "parameter",
    keep_responses: bool = False,
    **settings,
) -> Sweep:
    """Vmap over values of one model field: `where(model)` takes each of `values` in turn.

    Example: `sweep_parameter(model, lambda m: m.bearings[0].k, ks, jg.LevelFlight(0.0))`
    (each `ks[i]` of shape (6,)).
    """
    values = jnp.asarray(values, dtype=float)

    def one(v):
        m = eqx.tree_at(where, model, v)
        res = simulate(m, maneuver, **settings)
        return res, summarize(res)

    res, summ = jax.vmap(one)(values)
    n = values.shape[0]
    ax = jnp.full((n,), -maneuver.a_eff(0.0)[0] / G0)
    return Sweep(overload_g=ax, summary=summ, responses=res if keep_responses else None,
                 parameter=values, parameter_name=name)
