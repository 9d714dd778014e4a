"""The notebooks in ``notebooks/`` run top to bottom, and the committed ones carry figures.

Execution: every notebook runs in its own Python kernel (nbclient) with
``UAH_NOTEBOOK_SIZE=ci`` (fewer seeds, particles and keys, smaller budgets, and fewer
compiled programs: on a CPU compiling is most of a notebook's time, so the ci size skips
the swept shapes and the study rows that no later cell reads; each notebook says at its
top what it shrinks), one test per notebook, so pytest-xdist spreads them over its
workers (longest first); a cell that raises fails that notebook's test with the cell's
traceback. The notebooks keep their compiled programs in the run's temporary cache
folder (``tests/conftest.py``), not in the user's. The executed
copies stay in memory: the committed files keep the outputs of a full-size run.

Committed outputs: every code cell has been executed, no output is an error, each
notebook shows at least one figure (``image/png``) and stays small enough to read on a
repository page, so a cleared or half-run notebook cannot be committed unnoticed.
"""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

FOLDER = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = ("01_quickstart.ipynb", "02_threat_forecast.ipynb",
             "03_compare_optimisers.ipynb", "04_mission.ipynb")
#: Longest first, so that the workers finish at about the same time.
RUN_ORDER = ("04_mission.ipynb", "01_quickstart.ipynb", "03_compare_optimisers.ipynb",
             "02_threat_forecast.ipynb")
CELL_TIMEOUT_S = 600
MAX_BYTES = 2_000_000


def _execute(name: str) -> tuple[str, str | None]:
    """Runs notebook ``name`` at the ci size: ``(name, None)`` or ``(name, error)``."""
    path = FOLDER / name
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                                     resources={"metadata": {"path": str(FOLDER)}})
    env = dict(os.environ, UAH_NOTEBOOK_SIZE="ci")
    try:
        asyncio.run(client.async_execute(env=env))
    except nbclient.exceptions.CellExecutionError as e:
        return name, str(e)
    return name, None


def test_the_notebooks_folder_holds_the_four_notebooks():
    assert sorted(p.name for p in FOLDER.glob("*.ipynb")) == list(NOTEBOOKS)
    assert sorted(RUN_ORDER) == list(NOTEBOOKS)


@pytest.mark.parametrize("name", RUN_ORDER)
def test_notebook_runs_top_to_bottom(name):
    _, error = _execute(name)
    assert error is None, f"{name} failed at UAH_NOTEBOOK_SIZE=ci:\n{error}"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_notebook_is_executed_with_figures(name):
    path = FOLDER / name
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code" and c.source.strip()]
    assert code, f"{name} has no code cells"
    unexecuted = [i for i, c in enumerate(code) if c.execution_count is None]
    assert not unexecuted, (f"{name}: code cells {unexecuted} were not executed; run the "
                            "notebook at full size and commit its outputs")
    counts = [c.execution_count for c in code]
    assert counts == sorted(counts), f"{name}: cells were executed out of order ({counts})"
    errors = [o.get("ename") for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{name}: stored outputs hold errors {errors}"
    pngs = sum("image/png" in o.get("data", {}) for c in code for o in c.outputs)
    assert pngs >= 1, f"{name}: no stored figure (image/png output)"
    size = path.stat().st_size
    assert size < MAX_BYTES, f"{name} is {size / 1e6:.2f} MB; lower the figures' dpi or size"
