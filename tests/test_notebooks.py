"""The notebooks run in a real Jupyter kernel (nbclient), top to bottom, at their own small
sizes, and draw their figures; and they are stored executed, with those figures, so that they
read on a code host without running (`python -m experiments.run_notebooks` refreshes them)."""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def execute(path: pathlib.Path):
    """The notebook executed top to bottom in its own folder, as experiments/run_notebooks.py
    stores it (raises CellExecutionError on the first failing cell)."""
    nb = nbformat.read(path, as_version=4)
    resources = {"metadata": {"path": str(path.parent)}}
    NotebookClient(nb, timeout=900, kernel_name="python3", resources=resources).execute()
    return nb


def _figures(nb) -> int:
    return sum(
        "image/png" in out.get("data", {})
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_in_a_kernel_and_draws_its_figures(path):
    stored = nbformat.read(path, as_version=4)
    drawing = sum("plt.show()" in c.source for c in stored.cells if c.cell_type == "code")
    fresh = execute(path)  # raises CellExecutionError on the first failing cell
    assert drawing >= 1 and _figures(fresh) == drawing


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stored_with_its_outputs(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code), "run experiments/run_notebooks.py"
    assert _figures(nb) == sum("plt.show()" in c.source for c in code)
