"""Execute the notebooks with a Jupyter kernel and store them with their outputs (plots), so
that they read on a code host without running them.

    python -m experiments.run_notebooks [notebooks/explore.ipynb ...]
"""

from __future__ import annotations

import pathlib
import sys

import nbformat
from nbclient import NotebookClient

ROOT = pathlib.Path(__file__).resolve().parents[1]


def execute(path: pathlib.Path) -> nbformat.NotebookNode:
    """The notebook at `path`, executed top to bottom in its own folder (raises
    nbclient.exceptions.CellExecutionError on the first failing cell)."""
    nb = nbformat.read(path, as_version=4)
    nbformat.validator.normalize(nb)
    client = NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    return nb


def main() -> None:
    paths = [pathlib.Path(p) for p in sys.argv[1:]] or sorted((ROOT / "notebooks").glob("*.ipynb"))
    for path in paths:
        nb = execute(path)
        nbformat.write(nb, path)
        print(path)


if __name__ == "__main__":
    main()
