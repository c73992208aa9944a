"""Result codes of jaxgear's solves (an `equinox.Enumeration`, extending diffrax's).

`Response.result` is a :class:`RESULTS` item. It is `RESULTS.successful` when the time
integration succeeded and the state stayed inside the model's range; otherwise it names the
first thing that went wrong, checked in this order: a diffrax failure (step limit, step-size
collapse, ...), the static equilibrium did not converge, a non-finite state, the
centre-distance offset outside the range over which the mesh stiffness is fitted, a negative
mesh stiffness, a negative contact length, a negative backlash. `simulate(..., throw=False)`
never raises for these; `throw=True` raises with the one-line message of the code.
:func:`result_message` turns a result (one case, or the first failure of a batch) into that
line for a command-line tool.
"""

from __future__ import annotations

import diffrax as dfx
import jax
import numpy as np

__all__ = ["RESULTS", "result_message"]


class RESULTS(dfx.RESULTS):  # pyright: ignore[reportGeneralTypeIssues]
    """diffrax's result codes plus jaxgear's own (module docstring)."""

    static_equilibrium_failed = (
        "static equilibrium did not converge (Newton iteration of the mean loads): the loads "
        "are beyond what the model can carry or the structure is not held"
    )
    nonfinite_state = (
        "non-finite state (NaN or inf) during the time integration: the model is unstable or "
        "the solver settings are too coarse"
    )
    center_distance_out_of_range = (
        "centre-distance offset Δa left the range |Δa| <= da_max over which the mesh stiffness "
        "and geometry are fitted (the overload or the compliance is too large for the model)"
    )
    negative_mesh_stiffness = (
        "mesh stiffness k_m < 0: the stiffness model is evaluated outside its range"
    )
    negative_contact_length = "contact-line length < 0: the contact model is evaluated outside its range"
    negative_backlash = "backlash half gap b < 0: the teeth interfere (centre distance too small)"


def result_message(result: RESULTS) -> str | None:
    """One line saying what went wrong, or None for success.

    **Arguments:**

    - `result`: `Response.result` of one case, or of a batch (then the first failing case is
      reported, with its index).

    **Returns:** e.g. ``"non-finite state (NaN or inf) during ..."``; None if every case
    succeeded.
    """
    codes = np.asarray(jax.tree_util.tree_leaves(result)[0])
    ok = np.asarray(jax.tree_util.tree_leaves(RESULTS.successful)[0])
    bad = np.flatnonzero(codes.reshape(-1) != ok)
    if bad.size == 0:
        return None
    i = int(bad[0])
    item = jax.tree_util.tree_map(lambda v: np.asarray(np.asarray(v).reshape(-1)[i]), result)
    try:
        text = RESULTS[item]
    except ValueError:  # an item of diffrax's (parent) enumeration
        text = RESULTS[RESULTS.promote(item)]
    msg = " ".join(text.split())
    return msg if codes.ndim == 0 else f"case {i}: {msg}"
