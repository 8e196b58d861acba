"""Benchmarks: the step and the solve against the peer codes and across versions, paired
in one process; the shared helpers in `common.py` and `peers.py`, the tables in `results/`."""

import functools

from experiments import tables

RESULTS = tables.results_folder(__file__)
write_table = functools.partial(tables.write_table, RESULTS)
