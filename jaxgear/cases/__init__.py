"""Built-in cases (docs/reference-cases.md): the accessory-gearbox stage and the centrifuge
test rig.

Each factory returns a :class:`jaxgear.Case`. The same cases ship as TOML files beside this
module (`agb.toml`, `centrifuge_rig.toml`), written by `save_case` and checked in the tests to
load back equal.
"""

from ._agb import agb
from ._rig import centrifuge_rig

BUILTIN = {"agb": agb, "centrifuge_rig": centrifuge_rig}

__all__ = ["BUILTIN", "agb", "centrifuge_rig", "get"]


def get(name: str):
    """The built-in case called `name` (see `BUILTIN`)."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValueError(f"unknown built-in case {name!r}; built-in cases are {sorted(BUILTIN)}") from None
