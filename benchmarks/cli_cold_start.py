"""Wall time of `jaxgear run` from a cold start: first run, second run, compile cache emptied.

Each run is a fresh process (`python -m jaxgear.cli`), as a user's would be. The three runs
share one `JAXGEAR_CACHE` folder:

1. empty caches (the casing is condensed and everything compiles);
2. the same command again (condensed casing and compiled programs from the caches);
3. the compilation cache emptied, the casing cache kept (what the compilation cache saves is
   the difference between 3 and 2).

Run: `python benchmarks/cli_cold_start.py [--repeats 1] [-- extra jaxgear run arguments]`.
Timings depend on the machine load; state it with the numbers.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT = ["centrifuge_rig_linear", "--mesh-size", "40", "--duration", "0.02", "--transient", "0.01"]


def _run(args: list[str], cache: Path, out: Path) -> float:
    env = dict(os.environ, JAXGEAR_CACHE=str(cache))
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "jaxgear.cli", "run", *args, "--out", str(out),
                        "--quiet"], env=env, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"jaxgear run failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("extra", nargs="*", help="jaxgear run arguments (default: a coarse rig)")
    a = ap.parse_args()
    args = a.extra or DEFAULT
    for k in range(a.repeats):
        with tempfile.TemporaryDirectory() as d:
            cache, out = Path(d) / "cache", Path(d) / "out"
            t1 = _run(args, cache, out)
            t2 = _run(args, cache, out)
            shutil.rmtree(cache / "jax-compilation")
            t3 = _run(args, cache, out)
        print(f"repeat {k + 1}: first {t1:.1f} s, second {t2:.1f} s, "
              f"compilation cache emptied {t3:.1f} s  (jaxgear run {' '.join(args)})")


if __name__ == "__main__":
    main()
