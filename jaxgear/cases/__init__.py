"""Built-in cases (docs/reference-cases.md): the accessory-gearbox stage and the centrifuge
test rig.

- `agb`, `centrifuge_rig`: the built-in cases, on catalogue rolling-element bearings sized to
  their journals (docs/bearings.md; one reason per bearing in `_agb.py`, `_rig.py`). `agb` is
  the command line's default case.
- `agb_linear`, `centrifuge_rig_linear`: the same gearboxes on linear bearings (constant 6x6
  springs), built from their own definitions; for comparison, and the cases of every result
  recorded with linear bearings (the regression references, the benchmarks, the studies that
  say so in experiments/README.md).
- `agb_rolling`, `centrifuge_rig_rolling`: aliases of `agb` and `centrifuge_rig` (the same
  bearings, only the name differs), the names under which the rolling-bearing studies were
  recorded (`experiments/rolling_bearings.py`, `experiments/shaft_design.py --case
  agb_rolling`).

- `TRAINS`: the built-in gear trains (docs/gear-trains.md), each a :class:`jaxgear.Train`:
  `accessory_train` (linear bearings, the recorded train results) and
  `accessory_train_rolling` (the same train on catalogue rolling-element bearings).

Each factory in `BUILTIN` returns a :class:`jaxgear.Case`. The same cases ship as TOML files beside this
module (`NAME.toml` for every name in `BUILTIN`), written by `save_case` (`jaxgear cases --save
jaxgear/cases`) and checked in the tests to load back equal.
"""

import dataclasses

from ._agb import agb, agb_linear
from ._rig import centrifuge_rig, centrifuge_rig_linear
from ._train import accessory_train, accessory_train_rolling

#: built-in gear trains (jaxgear.Train; docs/gear-trains.md), apart from BUILTIN's two-shaft cases
TRAINS = {"accessory_train": accessory_train, "accessory_train_rolling": accessory_train_rolling}


def agb_rolling():
    """Alias of `agb` (the same rolling-element bearings) under the name of the recorded
    rolling-bearing studies; only `name` and the description's first words differ."""
    case = agb()
    return dataclasses.replace(case, name="agb_rolling",
                               description=f"Alias of agb. {case.description}")


def centrifuge_rig_rolling():
    """Alias of `centrifuge_rig` (see `agb_rolling`)."""
    case = centrifuge_rig()
    return dataclasses.replace(case, name="centrifuge_rig_rolling",
                               description=f"Alias of centrifuge_rig. {case.description}")


BUILTIN = {"agb": agb, "centrifuge_rig": centrifuge_rig, "agb_linear": agb_linear,
           "centrifuge_rig_linear": centrifuge_rig_linear, "agb_rolling": agb_rolling,
           "centrifuge_rig_rolling": centrifuge_rig_rolling}

#: the aliases in BUILTIN and the case each one names
ALIASES = {"agb_rolling": "agb", "centrifuge_rig_rolling": "centrifuge_rig"}

__all__ = ["ALIASES", "BUILTIN", "TRAINS", "agb", "agb_linear", "agb_rolling", "centrifuge_rig",
           "centrifuge_rig_linear", "centrifuge_rig_rolling", "get"]


def get(name: str):
    """The built-in case called `name` (see `BUILTIN`)."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValueError(f"unknown built-in case {name!r}; built-in cases are {sorted(BUILTIN)}") from None
