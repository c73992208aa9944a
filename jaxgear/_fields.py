"""Field declaration and validation helpers shared by the case data models
(:mod:`jaxgear.case` for the two-shaft case, :mod:`jaxgear.train` for gear trains).

- :class:`CaseError`: the error every validation raises, naming the field and the value;
- :func:`unit_field`: a dataclass field with its unit and doc in the metadata (what the case
  file reader and writer and the generated case-file reference read);
- :func:`raise_field_error`, :func:`check_positive`, :func:`check_nonneg`,
  :func:`check_finite`, :func:`coerce_floats`: the checks run in ``__post_init__``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, get_args, get_origin, get_type_hints

__all__ = ["CaseError", "check_finite", "check_nonneg", "check_positive", "coerce_floats",
           "field_error", "raise_field_error", "si_unit", "unit_field"]


class CaseError(ValueError):
    """A case (or case file) is invalid. The message names the field and the value.

    Raised by the data model's validation, it also carries what it is about, so that the case
    file reader can say it again in the file's own keys and units
    (``operating.speed_rpm = 0: must be a finite number > 0``):

    - `owner`: the class whose field is wrong (None for a plain message);
    - `field`: the field's path below `owner` (``"speed"``, ``"nodes[2].z"``, ``"casing.size"``);
    - `value`: the wrong value (SI);
    - `expected`: what was expected, with ``{name}`` placeholders for the quantities in `refs`;
    - `refs`: ``{name: (SI value, case-file unit or None)}``.
    """

    def __init__(self, message: str, *, owner: type | None = None, field: str | None = None,
                 value: Any = None, expected: str = "",
                 refs: dict[str, tuple[float, str | None]] | None = None):
        super().__init__(message)
        self.owner = owner
        self.field = field
        self.value = value
        self.expected = expected
        self.refs = dict(refs or {})

    def within(self, owner: type, prefix: str) -> CaseError:
        """The same error seen from `owner`, whose field `prefix` holds the erring object."""
        if self.field is None:
            return CaseError(f"{owner.__name__}.{prefix}: {self}")
        return field_error(owner, f"{prefix}.{self.field}", self.value, self.expected, self.refs)


# SI unit of each case-file unit, for messages about values given in SI (the Python API)
def si_unit(unit: str | None) -> str:
    si = {"mm": "m", "um": "m", "deg": "rad", "rpm": "rad/s", "kW": "W", "GPa": "Pa",
          "g": "m/s^2", "kg_m2": "kg m^2", "kg_m3": "kg/m^3", "N_per_m": "N/m",
          "Nm_per_rad": "N m/rad", "Ns_per_m": "N s/m", "Nms_per_rad": "N m s/rad",
          "Nm": "N m", "kN": "N"}
    return si.get(unit, unit or "")


def field_error(owner: type, field: str, value: Any, expected: str,
           refs: dict[str, tuple[float, str | None]]) -> CaseError:
    text = expected
    if refs:
        # a quantity named after a field of `owner` is said as "name = value unit"
        names = {f.name for f in dataclasses.fields(owner)} if dataclasses.is_dataclass(owner) else set()
        text = expected.format(**{
            k: (f"{k} = " if k in names else "") + f"{v:.4g} {si_unit(u)}".rstrip()
            for k, (v, u) in refs.items()})
    return CaseError(f"{owner.__name__}.{field} = {value!r}: {text}", owner=owner, field=field,
                     value=value, expected=expected, refs=refs)


def unit_field(unit: str | None = None, doc: str = "", **kw) -> Any:
    return field(metadata={"unit": unit, "doc": doc}, **kw)


def raise_field_error(obj, name, value, expected, **refs):
    """Raise the CaseError of field `name` of `obj` (refs: name=(SI value, file unit))."""
    raise field_error(type(obj), name, value, expected, refs)


def check_positive(obj, *names):
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise_field_error(obj, n, v, "must be a finite number > 0")


def check_nonneg(obj, *names):
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise_field_error(obj, n, v, "must be a finite number >= 0")


def check_finite(obj, *names):
    for n in names:
        v = getattr(obj, n)
        vals = v if isinstance(v, tuple) else (v,)
        for x in vals:
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise_field_error(obj, n, v, "must be finite numbers")


def coerce_floats(obj):
    """Turn ints into floats and lists into tuples for float-typed fields (TOML gives ints)."""
    hints = get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        t = hints[f.name]
        if t is float and isinstance(v, int) and not isinstance(v, bool):
            object.__setattr__(obj, f.name, float(v))
        elif get_origin(t) is tuple and isinstance(v, list):
            object.__setattr__(obj, f.name, tuple(v))
            v = tuple(v)
        if get_origin(t) is tuple and get_args(t)[:1] == (float,) and isinstance(v, tuple):
            object.__setattr__(
                obj,
                f.name,
                tuple(float(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in v),
            )
