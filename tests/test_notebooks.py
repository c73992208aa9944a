"""The notebooks execute top to bottom (nbclient) with JAXGEAR_QUICK=1 (short settings).

Each notebook asserts its own results (finite summaries, FD agreement of the gradients, a
decreasing optimisation history), so a notebook that runs but computes nonsense fails too.
"""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))
#: notebooks run only in the slow tier (the sensitivity-and-design walkthrough differentiates
#: and optimises through the full solve: minutes even with JAXGEAR_QUICK=1)
SLOW = {"01_quickstart", "02_overload_sweep", "03_sensitivity_and_design", "04_shaft_design"}


def test_all_notebooks_found():
    names = [p.name for p in NOTEBOOKS]
    assert names == ["01_quickstart.ipynb", "02_overload_sweep.ipynb",
                     "03_sensitivity_and_design.ipynb", "04_shaft_design.ipynb"]


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW else p for p in NOTEBOOKS],
    ids=[p.stem for p in NOTEBOOKS],
)
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("JAXGEAR_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
