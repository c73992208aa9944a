"""Shared test helpers."""

import jax
import numpy as np


def tree_allclose(x, y, *, rtol=1e-5, atol=1e-8):
    xs, ys = jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y)
    return len(xs) == len(ys) and all(
        np.allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol) for a, b in zip(xs, ys)
    )


def central_difference(f, x, h):
    """Central finite difference of scalar f at scalar x with step h."""
    return (f(x + h) - f(x - h)) / (2.0 * h)


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))
