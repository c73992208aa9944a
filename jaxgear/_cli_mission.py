"""`jaxgear mission CASE MISSION.toml`: bearing life over a mission profile (docs/bearings.md#life).

Wired into `jaxgear.cli` as a subcommand. MISSION.toml lists the segments:

```toml
[[segment]]
name = "cruise"
hours = 9.0
load_factor_g = [0.0, 0.0, 0.0]   # overload along body (x, y, z) on top of 1 g, as in a case

[[segment]]
name = "turn_3g"
hours = 1.0
load_factor_g = [0.0, 2.0, 0.0]
```

Each segment's life is taken at its static equilibrium (`jaxgear.static_life`); the mission
life is their Palmgren–Miner combination (`jaxgear.mission_life`). Prints one row per
segment and the mission row (L10h and L10r per rolling bearing, hours). Exit codes: 0 done,
2 bad input (one line naming the file and the key).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

HELP = "bearing life over a mission profile (Palmgren-Miner)"
DESCRIPTION = ("Compute the ISO 281 and load-distribution lives of every rolling bearing of CASE "
               "for each segment of MISSION.toml at its static equilibrium, and combine them "
               "over the segment durations by Palmgren-Miner.")


class MissionError(ValueError):
    """A bad mission file (one line naming the file and the key)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `mission` command's own arguments (CASE, MISSION.toml)."""
    p.add_argument("case", metavar="CASE", help="a case file (.toml) or a built-in case name")
    p.add_argument("mission", metavar="MISSION.toml", help="the mission segments")


def read_mission(path: str | pathlib.Path) -> list[tuple[str, tuple[float, float, float], float]]:
    """The segments of a mission file: `[(name, load_factor_g (x, y, z), hours), ...]`."""
    import tomllib

    p = pathlib.Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise MissionError(f"{p}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise MissionError(f"{p}: not valid TOML ({e})") from None
    segs = data.get("segment")
    if not isinstance(segs, list) or not segs:
        raise MissionError(f"{p}: needs at least one [[segment]] table")
    out = []
    for i, s in enumerate(segs):
        where = f"{p}: segment[{i}]"
        unknown = set(s) - {"name", "hours", "load_factor_g"}
        if unknown:
            raise MissionError(f"{where}: unknown key(s) {sorted(unknown)}; expected name, hours, "
                               "load_factor_g")
        name = s.get("name", f"segment{i + 1}")
        h = s.get("hours")
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not math.isfinite(h) or h <= 0:
            raise MissionError(f"{where}.hours = {h!r}: must be a number of hours > 0")
        lf = s.get("load_factor_g", [0.0, 0.0, 0.0])
        if (not isinstance(lf, list) or len(lf) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in lf)):
            raise MissionError(f"{where}.load_factor_g = {lf!r}: expected 3 finite numbers (g)")
        out.append((str(name), tuple(float(v) for v in lf), float(h)))
    return out


def run(args: argparse.Namespace) -> int:
    """Run the `mission` subcommand; returns the exit code."""
    import jax.numpy as jnp

    from . import cases
    from ._build import build
    from .casefile import load_case
    from .life import mission_life
    from .maneuver import LevelFlight
    from .rolling import RollingBearing
    from .units import G0

    try:
        segs = read_mission(args.mission)
        src = pathlib.Path(args.case)
        case = load_case(src) if src.suffix == ".toml" or src.exists() else cases.get(args.case)
    except (ValueError, KeyError) as e:
        print(f"jaxgear: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    model = build(case)
    rolling = [i for i, b in enumerate(model.bearings, 1) if isinstance(b, RollingBearing)]
    if not rolling:
        print(f"jaxgear: error: case {case.name!r} has no rolling bearings (type 'ball' or "
              "'roller'): no life to compute", file=sys.stderr)
        return 2
    man = [(n, LevelFlight(jnp.asarray(lf) * G0), h) for n, lf, h in segs]
    out = mission_life(model, man)
    cols = [f"bearing{i}_{k}" for i in rolling for k in ("L10h", "L10r")]
    w = max(12, *(len(n) for n, _, _ in segs))
    print(f"{'segment':{w}s} {'hours':>8s} " + " ".join(f"{c:>16s}" for c in cols))
    for n, _, h in segs:
        print(f"{n:{w}s} {h:8.3g} " + " ".join(f"{float(out[f'{n}.{c}']):16.4g}" for c in cols))
    print(f"{'mission':{w}s} {sum(h for _, _, h in segs):8.3g} "
          + " ".join(f"{float(out[f'{c}_mission']):16.4g}" for c in cols))
    return 0
