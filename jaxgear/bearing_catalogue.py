"""A small catalogue of common rolling bearings, selectable by designation (docs/bearings.md).

**Sources.**

- Boundary dimensions `d`, `D`, `B` (ISO 15 dimension series 02 and 03) and the basic load
  ratings `C`, `C0` and the calculation factor `f0`: the SKF rolling bearings catalogue
  (deep-groove ball bearings 62xx and 63xx, open design; cylindrical roller bearings
  NU 2xx ECP), transcribed by hand. Check them against the manufacturer's current
  catalogue before using them for a design decision.
- Number of rolling elements `Z`, element diameter `Dw` and roller length `Lw`:
  manufacturers do not publish their internal geometry. The ball values are the ones
  commonly tabulated for these series in textbooks (standard inch ball sizes); the roller
  values are **estimates** (a roller of `Dw ≈ 0.27 (D − d)` and `Lw ≈ Dw`, as many rollers as
  fit the pitch circle with a cage bar). They set the contact stiffness and the element
  loads; the life by ISO 281 uses the catalogue `C` only.
- Pitch diameter `dm = (d + D) / 2` (the usual estimate).

Units in the table: mm and kN. :func:`lookup` returns SI.
"""

from __future__ import annotations

import difflib
import math

__all__ = ["CATALOGUE", "lookup"]

# designation: (kind, d, D, B, C kN, C0 kN, f0, Z, Dw mm, Lw mm)
_BALL = {
    "6200": (10, 30, 9, 5.4, 2.36, 12, 8, 4.762),
    "6201": (12, 32, 10, 7.28, 3.1, 12, 7, 5.953),
    "6202": (15, 35, 11, 8.06, 3.75, 13, 8, 5.953),
    "6203": (17, 40, 12, 9.95, 4.75, 13, 8, 6.747),
    "6204": (20, 47, 14, 13.5, 6.55, 13, 8, 7.938),
    "6205": (25, 52, 15, 14.8, 7.8, 14, 9, 7.938),
    "6206": (30, 62, 16, 20.3, 11.2, 14, 9, 9.525),
    "6207": (35, 72, 17, 27.0, 15.3, 14, 9, 11.112),
    "6208": (40, 80, 18, 32.5, 19.0, 14, 9, 12.7),
    "6209": (45, 85, 19, 35.1, 21.6, 14, 10, 12.7),
    "6210": (50, 90, 20, 37.1, 23.2, 14, 10, 12.7),
    "6211": (55, 100, 21, 46.2, 29.0, 14, 10, 14.288),
    "6212": (60, 110, 22, 55.3, 36.0, 14, 10, 15.875),
    "6300": (10, 35, 11, 8.52, 3.4, 11, 7, 6.35),
    "6301": (12, 37, 12, 10.1, 4.15, 11, 7, 6.747),
    "6302": (15, 42, 13, 11.9, 5.4, 12, 7, 7.144),
    "6303": (17, 47, 14, 14.3, 6.55, 12, 7, 8.731),
    "6304": (20, 52, 15, 16.8, 7.8, 12, 7, 9.525),
    "6305": (25, 62, 17, 23.4, 11.6, 12, 7, 11.5),
    "6306": (30, 72, 19, 29.6, 16.0, 13, 8, 12.303),
    "6307": (35, 80, 21, 35.1, 19.0, 13, 8, 13.494),
    "6308": (40, 90, 23, 42.3, 24.0, 13, 8, 15.081),
    "6309": (45, 100, 25, 55.3, 31.5, 13, 8, 17.462),
    "6310": (50, 110, 27, 65.0, 38.0, 13, 8, 19.05),
    "6311": (55, 120, 29, 74.1, 45.0, 13, 8, 20.638),
    "6312": (60, 130, 31, 85.2, 52.0, 13, 8, 22.225),
}
# NU 2xx ECP: (d, D, B, C kN, C0 kN); Z, Dw, Lw estimated below
_ROLLER = {
    "NU204": (20, 47, 14, 28.5, 22.0),
    "NU205": (25, 52, 15, 32.5, 27.0),
    "NU206": (30, 62, 16, 44.0, 36.5),
    "NU207": (35, 72, 17, 56.0, 48.0),
    "NU208": (40, 80, 18, 62.0, 53.0),
    "NU209": (45, 85, 19, 69.5, 64.0),
    "NU210": (50, 90, 20, 73.5, 69.5),
    "NU211": (55, 100, 21, 96.5, 95.0),
    "NU212": (60, 110, 22, 108.0, 102.0),
}


def _roller_geometry(d: float, D: float) -> tuple[int, float, float]:
    """Estimated Z, Dw, Lw (mm) of a cylindrical roller bearing (module docstring)."""
    dw = round(0.27 * (D - d), 1)
    dm = 0.5 * (d + D)
    z = math.floor(math.pi * dm / (1.25 * dw))
    return z, dw, dw


def _entries() -> dict[str, dict]:
    out: dict[str, dict] = {}
    for k, (d, D, B, C, C0, f0, z, dw) in _BALL.items():
        out[k] = {"kind": "ball", "d": d, "D": D, "B": B, "C": C, "C0": C0, "f0": f0, "Z": z,
                  "Dw": dw, "Lw": 0.0, "dm": 0.5 * (d + D)}
    for k, (d, D, B, C, C0) in _ROLLER.items():
        z, dw, lw = _roller_geometry(float(d), float(D))
        out[k] = {"kind": "roller", "d": d, "D": D, "B": B, "C": C, "C0": C0, "f0": 0.0, "Z": z,
                  "Dw": dw, "Lw": lw, "dm": 0.5 * (d + D)}
    return out


#: designation -> entry in catalogue units (mm, kN): kind, d, D, B, C, C0, f0, Z, Dw, Lw, dm
CATALOGUE: dict[str, dict] = _entries()


def _normalise(designation: str) -> str:
    return designation.replace(" ", "").upper()


def lookup(designation: str) -> dict:
    """The catalogue entry of `designation` in SI (m, N), e.g. ``"6205"`` or ``"NU 205"``.

    **Arguments:**

    - `designation`: the bearing designation (spaces and case are ignored).

    **Returns:** dict with `kind` ('ball' or 'roller'), `d`, `D`, `B`, `Dw`, `Lw`, `dm` (m),
    `C`, `C0` (N), `f0`, `Z`. Raises `KeyError` naming the designation (with a
    suggestion) when it is not in the catalogue.
    """
    key = _normalise(str(designation))
    if key not in CATALOGUE:
        close = difflib.get_close_matches(key, list(CATALOGUE), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise KeyError(f"unknown bearing designation {designation!r}{hint}; the catalogue has "
                       f"{', '.join(CATALOGUE)}")
    e = dict(CATALOGUE[key])
    for k in ("d", "D", "B", "Dw", "Lw", "dm"):
        e[k] = e[k] / 1000.0
    e["C"], e["C0"] = float(e["C"]) * 1000.0, float(e["C0"]) * 1000.0
    return e
