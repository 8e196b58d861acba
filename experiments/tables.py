"""The tables of the experiment scripts: Markdown and CSV files in a `results/` folder, the
folder next to the scripts or, where `EXPERIMENTS_RESULTS` names one, that folder (the quick
validation writes there, leaving the current tables alone)."""

from __future__ import annotations

import csv
import os


def results_folder(package_file: str) -> str:
    """The folder the scripts of the package at `package_file` write their results to."""
    here = os.path.join(os.path.dirname(os.path.abspath(package_file)), "results")
    return os.environ.get("EXPERIMENTS_RESULTS") or here


def write_table(results: str, name: str, rows: list[dict], floats: str = "{:.4g}") -> str:
    """Print `rows` as a Markdown table and save it as <results>/<name>.md and .csv."""
    os.makedirs(results, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    fmt = lambda v: floats.format(v) if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    text = "\n".join(lines)
    print(text)
    with open(os.path.join(results, f"{name}.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(results, f"{name}.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    return text
