"""The results tables of experiments/README.md are what the studies compute, to every digit
shown: the overload-sweep table (experiments/overload_sweep.py, full model and duration) and
the centrifuge rig's line table (experiments/centrifuge_validation.py).

Each study is run with its defaults (figures off) and every cell of the README table is
compared with the study's value rounded to the decimal places the cell shows. The rig's
lines are compared within half a unit of the last digit plus the accuracy experiments/README.md
states for each (measured against a run at a 100 times tighter tolerance): its adaptive step
sequence follows the last bits of the assembled operators, which differ between machines. Slow: both full studies, about a minute on a quiet 2-core machine.
"""

import decimal
import importlib.util
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "experiments" / "README.md").read_text(encoding="utf-8")
UM = 1e6


def _load(name):
    spec = importlib.util.spec_from_file_location(f"_tab_{name}", ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _table(heading: str) -> list[list[str]]:
    """The cells of the first Markdown table after the README heading `heading`."""
    text = README[README.index(heading):]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            break
    return rows[2:]  # without the header and the rule


def _shown(cell: str, value: float) -> bool:
    """Whether `value` rounded to the decimal places of `cell` is the number `cell` shows."""
    d = decimal.Decimal(cell.replace("+", ""))
    got = decimal.Decimal(repr(float(value))).quantize(d, rounding=decimal.ROUND_HALF_EVEN)
    return got == d  # -0.0 == 0.0 for the force balance


def _within(cell: str, value: float, rel: float) -> bool:
    """Whether `value` is within half a unit of the last digit `cell` shows plus `rel` of itself
    (a table whose stated accuracy is coarser than the rounding of its digits)."""
    d = decimal.Decimal(cell.replace("+", ""))
    half = 0.5 * 10.0 ** d.as_tuple().exponent
    return abs(float(value) - float(d)) <= half + rel * abs(float(value))


def _check(rows, values, accuracy=None) -> list[str]:
    """The cells that do not show their value: rounded to the digits shown, or, where
    `accuracy(row)` gives a relative accuracy, within half a unit plus that accuracy."""
    bad = []
    for row in rows:
        rel = accuracy(row) if accuracy is not None else None
        for j, cell in enumerate(row):
            if j == 0 or cell == "":  # the row label, an empty cell
                continue
            v = values(row, j)
            if v is None:
                continue
            ok = _shown(cell, v) if rel is None or j == 1 else _within(cell, v, rel)
            if not ok:
                bad.append(f"row {row[0]!r}, column {j}: shows {cell}, computed {v!r}")
    return bad


@pytest.mark.slow
def test_overload_sweep_table_digits(tmp_path):
    mod = _load("overload_sweep")
    r = mod.main(out=tmp_path, figures=False, verbose=False)
    S = {k: np.asarray(v) for k, v in r["sweep"].summary.items()}
    og = list(np.asarray(r["sweep"].overload_g))
    ex = r["extras"]
    cols = [None, ("center_distance_offset_mean", UM), ("mesh_stiffness_mean", 1e-9),
            ("mesh_stiffness_fm_amp", 1e-9), ("dte_mean", UM), ("dte_fm_amp", UM),
            ("backlash_mean", UM), ("mesh_force_radial_std", 1.0),
            ("mesh_force_tangential_std", 1.0), ("contact_stress_mean", 1e-6),
            ("contact_stress_fm_amp", 1e-6), ("bearing1_radial_mean", 1e-3),
            ("bearing2_radial_mean", 1e-3), ("bearing3_radial_mean", 1e-3),
            ("bearing4_radial_mean", 1e-3), "balance"]
    rows = _table("## Results: overload sweep")
    assert len(rows) == 7 and all(len(r_) == len(cols) for r_ in rows)

    def value(row, j):
        i = og.index(float(row[0]))
        if cols[j] is None:
            return None
        if cols[j] == "balance":
            return float(ex["bearing_sum_x"][i] - ex["inertia_x"][i])
        name, scale = cols[j]
        return float(S[name][i] * scale)

    assert _check(rows, value) == []


@pytest.mark.slow
def test_rig_line_table_digits(tmp_path):
    mod = _load("centrifuge_validation")
    r = mod.main(out=tmp_path, figures=False, verbose=False)
    lines = {lab: (f, np.asarray(a)) for lab, f, a in r["lines"]}
    rms = np.asarray(r["sweep"].summary["casing_accel_x_std"])
    rows = _table("## Results: centrifuge rig")
    assert len(rows) == 11

    def value(row, j):  # amplitudes in mm/s²
        if row[0].startswith("RMS"):
            return None if j == 1 else 1e3 * float(rms[j - 2])
        f, a = lines[row[0]]
        return float(f) if j == 1 else 1e3 * float(a[j - 2])

    # the accuracy experiments/README.md states for each line (the case tolerance against a run
    # at a 100 times tighter one): the adaptive step sequence depends on the last bits of the
    # assembled operators, so on another machine (or after a change of rounding) a line moves
    # by up to that much and its last digit may change
    acc = {"fm": 0.05, "2fm": 3e-3, "4fm": 1e-2, "9fm": 3e-3, "11fm": 3e-3}

    def accuracy(row):
        return 1e-4 if row[0].startswith("RMS") else acc.get(row[0], 7e-4)

    assert _check(rows, value, accuracy) == []
    for row in rows:  # the table's lines are the ten largest (and labelled as computed)
        assert re.fullmatch(r"(\d*fm|RMS a_x \(mm/s²\))", row[0]), row[0]
