"""A lineax LU solver that also works inside `jax.shard_map` (docs/scale-out.md).

With jax 0.10 the abstract value of an array inside `jax.shard_map` carries the manual mesh
axes as its `sharding`. lineax 0.1.1 compares the vector of a linear solve with the
operator's output structure *including* that sharding, and records the structures once
(when the operator is factorised) but re-derives the vector's without it (in the abstract
evaluation of its `linear_solve` primitive), so every solve inside `shard_map` fails with
"pytree does not match out_structure" (lineax's own `LU`, `QR`, ... alike). The static
equilibrium's optimistix root find solves with lineax, so the gearbox sweeps on several
devices hit it.

:class:`ShardableLU` is lineax's `LU` (the same `jax.scipy.linalg.lu_factor`/`lu_solve`
calls, so the same numbers bit for bit) whose structure check compares shapes and dtypes
only: the sharding of an array inside a `shard_map` is the same on every device by
construction, and it is not what a linear solve needs to check. Outside `shard_map` it is
lineax's `LU` exactly, gradients (the implicit adjoint's transposed solves) included.
Differentiating *inside* `shard_map` still fails, at a similar structure check in equinox's
closure conversion (optimistix's implicit derivative); the sharded sweeps and studies only
run forward.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy as jsp
import jax.tree_util as jtu
import lineax as lx
import numpy as np
from jaxtyping import Array, PyTree

__all__ = ["ShardableLU"]


def _structure(tree) -> tuple:
    """Shapes and dtypes of a pytree of arrays or shape records (no sharding), hashable."""
    leaves, treedef = jtu.tree_flatten(jax.eval_shape(lambda: tree))
    return treedef, tuple((tuple(x.shape), jnp.dtype(x.dtype)) for x in leaves)


def _ravel(tree, structure: tuple) -> Array:
    if _structure(tree) != structure:
        raise ValueError(f"ShardableLU: vector structure {_structure(tree)} does not match the "
                         f"operator's {structure}")
    leaves = jtu.tree_leaves(tree)
    dtype = jnp.result_type(*leaves)
    return jnp.concatenate([x.astype(dtype).reshape(-1) for x in leaves])


def _unravel(x: Array, structure: tuple):
    treedef, leaves = structure
    sizes = np.cumsum([math.prod(s) for s, _ in leaves[:-1]])
    parts = jnp.split(x, sizes)
    return jtu.tree_unflatten(treedef, [p.reshape(s).astype(d) for p, (s, d) in zip(parts, leaves)])


class ShardableLU(lx.AbstractLinearSolver):
    """LU solver for square nonsingular operators, usable inside `jax.shard_map`.

    A drop-in replacement for `lineax.LU()` (module docstring): pass it as the
    `linear_solver` of an optimistix solver or adjoint, or to `lineax.linear_solve`.
    """

    def init(self, operator: lx.AbstractLinearOperator, options: dict[str, Any]):
        del options
        if operator.in_size() != operator.out_size():
            raise ValueError("ShardableLU: the operator must be square "
                             f"({operator.out_size()} x {operator.in_size()})")
        if lx.is_diagonal(operator):
            lu = operator.as_matrix(), jnp.arange(operator.in_size(), dtype=jnp.int32)
        else:
            lu = jsp.linalg.lu_factor(operator.as_matrix())
        structures = (_structure(operator.out_structure()), _structure(operator.in_structure()))
        return lu, eqx.internal.Static(structures), eqx.internal.Static(False)

    def compute(self, state, vector: PyTree[Array], options: dict[str, Any]):
        del options
        lu_and_piv, structures, transpose = state
        out_s, in_s = structures.value
        x = jsp.linalg.lu_solve(lu_and_piv, _ravel(vector, out_s), trans=1 if transpose.value else 0)
        return _unravel(x, in_s), lx.RESULTS.successful, {}

    def transpose(self, state, options: dict[str, Any]):
        lu_and_piv, structures, transpose = state
        out_s, in_s = structures.value
        return (lu_and_piv, eqx.internal.Static((in_s, out_s)),
                eqx.internal.Static(not transpose.value)), {}

    def conj(self, state, options: dict[str, Any]):
        # conj(P L U) = P conj(L) conj(U): the same pivots and the same transpose flag
        (lu, piv), structures, transpose = state
        return ((lu.conj(), piv), structures, transpose), {}

    def assume_full_rank(self) -> bool:
        return True
