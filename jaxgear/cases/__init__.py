"""Built-in cases (docs/reference-cases.md): the accessory-gearbox stage and the centrifuge
test rig, each with linear bearings (`agb`, `centrifuge_rig`) and with rolling-element
bearings (`agb_rolling`, `centrifuge_rig_rolling`, docs/bearings.md). `agb_linear` and
`centrifuge_rig_linear` name the linear-bearing cases explicitly, for comparisons that must keep
linear bearings whatever the default built-in case is.

Each factory returns a :class:`jaxgear.Case`. The same cases ship as TOML files beside this
module (`agb.toml`, `centrifuge_rig.toml`), written by `save_case` and checked in the tests to
load back equal.
"""

from ._agb import agb
from ._rig import centrifuge_rig
from ._rolling import agb_rolling, centrifuge_rig_rolling
from ._train import accessory_train

#: built-in gear trains (jaxgear.Train; docs/gear-trains.md), apart from BUILTIN's two-shaft cases
TRAINS = {"accessory_train": accessory_train}


def agb_linear():
    """The AGB stage with its linear (constant 6x6 spring) bearings, kept under this name for
    comparison with the rolling-bearing case and for the recorded results."""
    import dataclasses

    return dataclasses.replace(agb(), name="agb_linear")


def centrifuge_rig_linear():
    """The centrifuge rig with its linear bearings (see `agb_linear`)."""
    import dataclasses

    return dataclasses.replace(centrifuge_rig(), name="centrifuge_rig_linear")


BUILTIN = {"agb": agb, "centrifuge_rig": centrifuge_rig, "agb_rolling": agb_rolling,
           "centrifuge_rig_rolling": centrifuge_rig_rolling, "agb_linear": agb_linear,
           "centrifuge_rig_linear": centrifuge_rig_linear}

__all__ = ["BUILTIN", "agb", "agb_linear", "agb_rolling", "centrifuge_rig", "centrifuge_rig_linear",
           "centrifuge_rig_rolling", "get"]


def get(name: str):
    """The built-in case called `name` (see `BUILTIN`)."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValueError(f"unknown built-in case {name!r}; built-in cases are {sorted(BUILTIN)}") from None
