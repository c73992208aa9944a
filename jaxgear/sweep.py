"""Vectorised sweeps: one compiled program for a whole overload envelope, across devices.

`sweep` simulates + summarises a batch of level-flight overloads (or any batch of maneuvers)
as one ODE (`jaxgear.solve.simulate_batch`); `sweep_parameter` vmaps over values of any array
field of the model (bearing stiffness, a disk mass, ...). Because the batched program is traced
once, the sweep compiles once whatever the number of cases.

**Groups and devices** (docs/scale-out.md). With `devices=` (a count, a list of devices or a
`jax.sharding.Mesh`) or `group_size=`, the cases are first *sorted by their expected cost*
(`sort_key`; by default the magnitude of the effective base acceleration, which sets how far
the mesh moves from its mean operating point) and cut into groups of `group_size`. Each group
is one batched ODE with its own adaptive step sequence and its own while loop, so a slow case
holds up only the cases of its group. The groups are dealt round-robin to the devices (so each
device gets a mix of cheap and expensive groups) and `jax.shard_map` runs each device's share,
one group after the other (`jax.lax.map`); there are no host round-trips inside the solve.
The result of a group does not depend on the device it ran on, so a sharded sweep equals the
single-device sweep with the same `group_size` to rounding — and, with a fixed step size, the
ungrouped sweep too. Over several processes (`jax.distributed.initialize`), `devices` may hold
every process's devices (`jax.devices()`); each process then computes its own share and the
results are gathered on every process.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .gearbox import Gearbox
from .maneuver import AbstractManeuver, LevelFlight
from .metrics import model_bearing_names, summarize
from .solve import Response, simulate, simulate_batch
from .units import G0

__all__ = ["Sweep", "device_mesh", "sharded_map", "sweep", "sweep_parameter"]

_AXIS = "cases"


class Sweep(eqx.Module):
    """Results of a sweep.

    **Fields:**

    - `overload_g`: the swept overload along x, in g, shape `(n,)` (NaN-free; for a
      parameter sweep, the overload of the common maneuver repeated).
    - `summary`: dict of summary metrics (the names of `jaxgear.summarize`), each `(n,)`.
    - `responses`: the batched :class:`jaxgear.Response` (leading axis n), or None.
    - `parameter`, `parameter_name`: swept parameter values and label (parameter sweeps).
    - `case`: the :class:`jaxgear.Case` the model was built from (static; its text goes into
      `to_xarray()`), or None.
    """

    overload_g: Float[Array, " n"]
    summary: dict
    responses: Response | None
    parameter: Float[Array, " n"] | None = None
    parameter_name: str | None = eqx.field(static=True, default=None)
    case: object = eqx.field(static=True, default=None)

    def to_xarray(self, case=None):
        """The sweep as a labelled `xarray.Dataset` (dimension "overload_g"); see `jaxgear.io`.

        It carries the case text (`case_toml`) and bearing names, as the CLI's results.nc
        does: those of the model's case (`self.case`) unless another `case` is given.
        """
        from .io import sweep_to_xarray

        return sweep_to_xarray(self, case=self.case if case is None else case)


# ------------------------------------------------------------------------ devices and groups



def _take(x: np.ndarray, index) -> np.ndarray:
    """`x[index]`: the host callback that hands each device its slice of a replicated array."""
    return x[index]

def device_mesh(devices: int | Sequence | jax.sharding.Mesh | None, *,
                where: str = "devices") -> jax.sharding.Mesh:
    """A 1-D device mesh (axis `"cases"`) from a device count, a list of devices or a mesh.

    **Arguments:**

    - `devices`: `None` (the first device), an integer `k` (the first `k` of `jax.devices()`,
      which over several processes lists every process's devices), a sequence of
      `jax.Device`, or a `jax.sharding.Mesh` (all its axes are flattened into one).
    - `where`: the argument name used in error messages.

    **Returns:** a `jax.sharding.Mesh` with the single axis `"cases"`.
    """
    if isinstance(devices, jax.sharding.Mesh):
        devs = list(np.asarray(devices.devices).reshape(-1))
    elif devices is None:
        devs = jax.devices()[:1]
    elif isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        avail = jax.devices()
        if not 1 <= int(devices) <= len(avail):
            raise ValueError(
                f"{where}={int(devices)}: only {len(avail)} device(s) exist "
                f"({avail[0].platform}); on a CPU, force more with "
                f"XLA_FLAGS=--xla_force_host_platform_device_count=N before importing jax"
            )
        devs = avail[: int(devices)]
    else:
        devs = list(devices)
        if not devs or not all(isinstance(d, jax.Device) for d in devs):
            raise ValueError(f"{where}={devices!r}: expected an int, a non-empty list of "
                             "jax.Device or a jax.sharding.Mesh")
        if len(set(devs)) != len(devs):
            raise ValueError(f"{where}: a device is listed twice ({devs})")
    return jax.sharding.Mesh(np.asarray(devs, dtype=object), (_AXIS,))


def _layout(n: int, n_dev: int, group_size: int, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Case index of every slot of the sharded batch, and the slot of each case.

    Group j holds `order[j*g:(j+1)*g]` (the last one padded with its last case); group j runs
    on device `j % n_dev` as that device's group `j // n_dev`; whole padding groups (copies of
    the last case) make the count a multiple of `n_dev`. The cases of a real group — and so
    its result — do not depend on `n_dev`.

    **Returns:** `slots` `(n_dev * groups_per_dev * g,)` (case of each slot) and `pos` `(n,)`
    (the slot holding each case in its real group).
    """
    g = group_size
    n_groups = math.ceil(n / g)
    per_dev = math.ceil(n_groups / n_dev)
    pre = np.full(per_dev * n_dev * g, order[-1], dtype=np.int64)
    pre[:n] = order
    j = np.arange(pre.size)
    group, r = j // g, j % g
    flat = ((group % n_dev) * per_dev + group // n_dev) * g + r
    slots = np.empty_like(pre)
    slots[flat] = pre
    pos = np.empty(n, dtype=np.int64)
    pos[order] = flat[:n]
    return slots, pos


def sharded_map(
    fn: Callable,
    batch,
    *,
    shared=None,
    devices: int | Sequence | jax.sharding.Mesh | None = None,
    group_size: int | None = None,
    sort_key: ArrayLike | None = None,
    where: str = "devices",
):
    """Map a batched function over groups of cases, the groups sharded across devices.

    **Arguments:**

    - `fn`: `fn(shared, group)` takes the shared data and a pytree of arrays with a leading
      axis `g` (one group of cases) and returns a pytree of arrays with the same leading axis.
      Define it once (a module-level function): it keys the compilation cache, so repeated
      calls with same-shaped batches compile once.
    - `batch`: a pytree of arrays with a leading axis `n` (non-array leaves are static).
    - `shared`: a pytree given whole to every group (e.g. the model); replicated on every
      device, its arrays traced (not baked into the program as constants).
    - `devices`: see :func:`device_mesh`.
    - `group_size`: cases per group `g` (default: all of a device's cases in one group).
    - `sort_key`: expected cost per case, shape `(n,)`; cases are grouped in ascending order
      of it (stable; default: the given order).
    - `where`: the argument name used in error messages.

    **Returns:** `fn`'s outputs for all `n` cases in the original order (NumPy arrays).
    """
    dyn, static = eqx.partition(batch, eqx.is_array)
    leaves = jax.tree_util.tree_leaves(dyn)
    if not leaves:
        raise ValueError("sharded_map: the batch has no array leaves")
    n = int(np.shape(leaves[0])[0])
    if n < 1 or any(np.shape(x)[:1] != (n,) for x in leaves):
        raise ValueError(f"sharded_map: every array of the batch needs the same leading axis "
                         f"(got shapes {[np.shape(x) for x in leaves]})")
    mesh = device_mesh(devices, where=where)
    n_dev = mesh.devices.size
    _check_group_size(group_size)
    if group_size is None:
        group_size = math.ceil(n / n_dev)
    group_size = int(min(group_size, n))
    if sort_key is None:
        order = np.arange(n)
    else:
        key = np.asarray(sort_key, dtype=float)
        if key.shape != (n,) or not np.all(np.isfinite(key)):
            raise ValueError(f"sort_key: expected {n} finite values, got shape {key.shape}")
        order = np.argsort(key, kind="stable")
    slots, pos = _layout(n, n_dev, group_size, order)
    per_dev = slots.size // (n_dev * group_size)
    host = jax.tree_util.tree_map(lambda x: np.asarray(x)[slots], dyn)
    sh_dyn, sh_static = eqx.partition(shared, eqx.is_array)
    multi = len({d.process_index for d in mesh.devices.reshape(-1)}) > 1
    if multi:
        # from the full host copy each process places only its addressable shards
        part = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(_AXIS))
        repl = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        host = jax.tree_util.tree_map(
            lambda x: jax.make_array_from_callback(x.shape, part, lambda i, x=x: x[i]), host)
        sh_dyn = jax.tree_util.tree_map(
            lambda x: jax.make_array_from_callback(
                x.shape, repl, functools.partial(_take, np.asarray(x))), sh_dyn)
    out = _sharded_run(fn, sh_dyn, sh_static, host, static, mesh, per_dev, group_size)
    if multi:
        from jax.experimental import multihost_utils

        out = multihost_utils.process_allgather(out, tiled=True)
    out = jax.tree_util.tree_map(np.asarray, out)
    return jax.tree_util.tree_map(lambda y: y[pos], out)


def gearbox_group_size(devices, group_size: int | None) -> int | None:
    """The group size a gearbox sweep may use on `devices` (checks `group_size`).

    Several CPU devices in one process (`--xla_force_host_platform_device_count`) share the
    process's intra-op thread pool, and jaxlib's batched LAPACK kernels (the LU of the static
    equilibrium and of the reduced mass matrix, batched over a group) wait on that pool from
    inside it: with a group of more than one case they can deadlock (measured with jax 0.10.2:
    a batched 100 × 100 solve hangs from a batch of 16 per device, or 4 of 300 × 300). There,
    groups of one case are used (the default) and a larger `group_size` is refused; one process
    per device (`jax.distributed`, docs/scale-out.md) or GPUs have no such limit.

    **Returns:** `group_size`, or 1 where it was None and the limit applies.
    """
    _check_group_size(group_size)
    mesh = device_mesh(devices)
    local = [d for d in mesh.devices.reshape(-1) if d.process_index == jax.process_index()]
    if len(local) > 1 and local[0].platform == "cpu":
        if group_size is not None and group_size > 1:
            raise ValueError(
                f"group_size={group_size}: with {len(local)} CPU devices in one process a group "
                "of several cases can deadlock jaxlib's batched LAPACK kernels; use "
                "group_size=1 or one process per device (jax.distributed, docs/scale-out.md)")
        return 1
    return group_size


def _check_group_size(group_size) -> None:
    if group_size is not None and (isinstance(group_size, bool) or not (
            isinstance(group_size, (int, np.integer)) and group_size >= 1)):
        raise ValueError(f"group_size={group_size!r}: must be an integer >= 1")


@eqx.filter_jit
def _sharded_run(fn, sh_dyn, sh_static, dyn, static, mesh, per_dev, group_size):
    spec = jax.sharding.PartitionSpec(_AXIS)

    def local(sd, d):
        # this device's share: (per_dev * g, ...) -> per_dev groups of g, one after the other
        sh = eqx.combine(sd, sh_static)
        grouped = jax.tree_util.tree_map(lambda x: x.reshape(per_dev, group_size, *x.shape[1:]), d)
        out = jax.lax.map(lambda gr: fn(sh, eqx.combine(gr, static)), grouped)
        return jax.tree_util.tree_map(lambda y: y.reshape(per_dev * group_size, *y.shape[2:]), out)

    if mesh.devices.size == 1:
        # one device: no shard_map needed
        return local(sh_dyn, dyn)
    # check_vma=False: the solve's while loops mix per-device and replicated values freely;
    # the static equilibrium's linear solves inside use jaxgear._linsolve.ShardableLU (lineax's
    # own fail inside shard_map with jax 0.10; docs/scale-out.md)
    return jax.shard_map(local, mesh=mesh, in_specs=(jax.sharding.PartitionSpec(), spec),
                         out_specs=spec, check_vma=False)(sh_dyn, dyn)


def _check_results(res: Response) -> None:
    import diffrax as dfx

    # the item's integer code is its one pytree leaf (no private attribute)
    codes = np.asarray(jax.tree_util.tree_leaves(res.result)[0]).reshape(-1)
    bad = np.flatnonzero(codes != np.asarray(jax.tree_util.tree_leaves(dfx.RESULTS.successful)[0]))
    if bad.size:
        raise RuntimeError(
            f"jaxgear.sweep: the time integration failed for case(s) {bad.tolist()} (step-size "
            "collapse, step limit or non-finite state); pass throw=False to keep the others "
            "and read Response.result"
        )


def _overload_key(maneuvers) -> np.ndarray:
    """Default expected-cost key: |a_eff(0)| + |Ω(0)| r_ref per case (m/s²; r_ref = 1 m)."""
    def key(m):
        k = jnp.linalg.norm(m.a_eff(0.0))
        if m.rotating:
            k = k + jnp.linalg.norm(m.omega(0.0)) ** 2
        return k

    return np.asarray(eqx.filter_vmap(key)(maneuvers))


# -------------------------------------------------------------------------------- sweeps


def sweep(
    model: Gearbox,
    accel_g: Float[ArrayLike, " n"] | None = None,
    *,
    maneuvers: AbstractManeuver | None = None,
    keep_responses: bool = True,
    devices: int | Sequence | jax.sharding.Mesh | None = None,
    group_size: int | None = None,
    sort_key: Float[ArrayLike, " n"] | None = None,
    **settings,
) -> Sweep:
    """Simulate and summarise a batch of overload cases in one vmapped program.

    **Arguments:**

    - `model`: a built :class:`jaxgear.Gearbox`.
    - `accel_g`: overloads along body x, in g (level flight plus gravity), shape `(n,)`.
    - `maneuvers`: instead of `accel_g`, a batched maneuver (array fields with a leading axis),
      e.g. `eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed=s))(speeds)`.
    - `keep_responses`: keep the time histories (else only the summaries).
    - `devices`: shard the cases across devices: a count, a list of `jax.Device` or a
      `jax.sharding.Mesh` (module docstring; docs/scale-out.md). Default: one device, and —
      without `group_size` — all cases in one batched ODE.
    - `group_size`: cases per batched ODE (each group has its own adaptive step sequence);
      default with `devices`: all of a device's cases.
    - `sort_key`: expected cost per case `(n,)` used to group similar cases; default the
      magnitude of the effective base acceleration (m/s²).
    - `settings`: `duration`, `transient`, `sample_rate`, `throw`, ... as for
      :func:`jaxgear.simulate`.

    **Returns:** a :class:`Sweep`. With groups, each case's summaries equal those of the
    single-device sweep with the same `group_size` to rounding.
    """
    if (accel_g is None) == (maneuvers is None):
        raise ValueError("sweep: give exactly one of accel_g or maneuvers")
    if accel_g is not None:
        accel_g = jnp.atleast_1d(jnp.asarray(accel_g, dtype=float))
        if accel_g.ndim != 1:
            raise ValueError(f"sweep: accel_g must be 1-D, got shape {accel_g.shape}")
        maneuvers = eqx.filter_vmap(lambda a: LevelFlight(a * G0))(accel_g)
    ax = jax.vmap(lambda m: -m.a_eff(0.0)[0] / G0)(maneuvers) if accel_g is None else accel_g

    if devices is None and group_size is None:
        # one ODE for the whole batch (see `jaxgear.solve.simulate_batch`), summaries vmapped
        res = simulate_batch(model, maneuvers, **settings)
        summ = eqx.filter_vmap(_summarize_for(model))(res)
        return Sweep(overload_g=ax, summary=summ, responses=res if keep_responses else None,
                     case=model.case)

    throw = settings.pop("throw", True)
    group_size = gearbox_group_size(devices, group_size)
    key = _overload_key(maneuvers) if sort_key is None else sort_key
    res, summ = _grouped(_sweep_group, (model, _settings_key(settings)), maneuvers,
                         devices=devices, group_size=group_size, sort_key=key)
    if throw:
        _check_results(res)
    return Sweep(overload_g=ax, summary=summ, responses=res if keep_responses else None,
                 case=model.case)


def _summarize_for(model):
    """`summarize` with the model's by-name bearing metrics (a gear train's; none for a case)."""
    names = model_bearing_names(model)
    return lambda res: summarize(res, bearing_names=names)


def _settings_key(settings: dict) -> tuple:
    return tuple(sorted(settings.items()))


def _sweep_group(shared, mans):
    model, settings = shared
    # errors are result codes inside the sharded program (no host callbacks); raised after
    res = simulate_batch(model, mans, throw=False, **dict(settings))
    return res, eqx.filter_vmap(_summarize_for(model))(res)


def _parameter_group(shared, vs):
    model, where, maneuver, settings = shared

    def one(v):
        res = simulate(eqx.tree_at(where, model, v), maneuver, throw=False, **dict(settings))
        return res, _summarize_for(model)(res)

    return jax.vmap(one)(vs)


def _grouped(fn, shared, batch, **kw):
    """`sharded_map` of a group function returning `(Response, summary)`; Response rebuilt."""
    device_mesh(kw.get("devices"))  # argument errors before tracing the solve
    _check_group_size(kw.get("group_size"))
    one = jax.tree_util.tree_map(lambda x: x[:1] if eqx.is_array(x) else x, batch)
    res_struct, _ = eqx.filter_eval_shape(fn, shared, one)
    res_arr, summ = sharded_map(_ArraysOnly(fn), batch, shared=shared, **kw)
    res = eqx.combine(jax.tree_util.tree_map(jnp.asarray, res_arr),
                      eqx.filter(res_struct, eqx.is_array, inverse=True))
    return res, {k: jnp.asarray(v) for k, v in summ.items()}


class _ArraysOnly(eqx.Module):
    """`fn` with the static fields of its Response dropped (a hashable wrapper)."""

    fn: Callable = eqx.field(static=True)

    def __call__(self, shared, group):
        res, summ = self.fn(shared, group)
        return eqx.filter(res, eqx.is_array), summ


def sweep_parameter(
    model: Gearbox,
    where: Callable,
    values: Float[ArrayLike, " n ..."],
    maneuver: AbstractManeuver,
    *,
    name: str = "parameter",
    keep_responses: bool = False,
    devices: int | Sequence | jax.sharding.Mesh | None = None,
    group_size: int | None = None,
    sort_key: Float[ArrayLike, " n"] | None = None,
    **settings,
) -> Sweep:
    """Vmap over values of one model field: `where(model)` takes each of `values` in turn.

    Example: `sweep_parameter(model, lambda m: m.bearings[0].k, ks, jg.LevelFlight(0.0))`
    (each `ks[i]` of shape (6,)).

    **Arguments:**

    - `model`, `maneuver`: a built :class:`jaxgear.Gearbox` and the common maneuver.
    - `where`: selects the swept field, as for `equinox.tree_at`.
    - `values`: the field's values, leading axis n.
    - `name`: label of the parameter.
    - `keep_responses`: keep the time histories.
    - `devices`, `group_size`, `sort_key`: as for :func:`sweep` (each case keeps its own
      step sequence here, so the result does not depend on the grouping; no default sort).
    - `settings`: as for :func:`jaxgear.simulate`.

    **Returns:** a :class:`Sweep` with `parameter` = `values`.
    """
    values = jnp.asarray(values, dtype=float)
    n = values.shape[0]
    ax = jnp.full((n,), -maneuver.a_eff(0.0)[0] / G0)

    if devices is None and group_size is None:
        def one(v):
            m = eqx.tree_at(where, model, v)
            res = simulate(m, maneuver, **settings)
            return res, _summarize_for(model)(res)

        res, summ = jax.vmap(one)(values)
        return Sweep(overload_g=ax, summary=summ, responses=res if keep_responses else None,
                     case=model.case, parameter=values, parameter_name=name)

    throw = settings.pop("throw", True)
    group_size = gearbox_group_size(devices, group_size)
    res, summ = _grouped(_parameter_group, (model, where, maneuver, _settings_key(settings)),
                         values, devices=devices, group_size=group_size, sort_key=sort_key)
    if throw:
        _check_results(res)
    return Sweep(overload_g=ax, summary=summ, responses=res if keep_responses else None,
                 case=model.case, parameter=values, parameter_name=name)
