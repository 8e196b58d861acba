"""Validation: one script per case against its analytic solution or experiment; the cases as
TOML in `cases/`, the cited data in `data/`, the current tables and figures in `results/`."""

import functools

from experiments import tables

RESULTS = tables.results_folder(__file__)
write_table = functools.partial(tables.write_table, RESULTS)
