"""Refresh the result tables in README.md and docs/*.md from experiments/*/results/*.md.

A table is marked in a page by
    <!-- table: NAME -->
    ...
    <!-- /table -->
and replaced by the contents of experiments/validation/results/NAME.md (or benchmarks/).

    python -m experiments.update_docs
"""

from __future__ import annotations

import glob
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
MARKED = re.compile(r"<!-- table: (\S+) -->.*?<!-- /table -->", flags=re.S)


def fill(match: re.Match) -> str:
    name = match.group(1)
    paths = glob.glob(os.path.join(HERE, "*", "results", f"{name}.md"))
    if paths:
        with open(paths[0], encoding="utf-8") as f:
            body = f.read().strip()
    else:
        body = f"(run the experiment: {name})"
    return f"<!-- table: {name} -->\n{body}\n<!-- /table -->"


def main() -> None:
    docs = sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")))
    pages = [os.path.join(ROOT, "README.md"), *docs]
    for page in pages:
        with open(page, encoding="utf-8") as f:
            text = f.read()
        new = MARKED.sub(fill, text)
        if new != text:
            with open(page, "w", encoding="utf-8") as f:
                f.write(new)


if __name__ == "__main__":
    main()
