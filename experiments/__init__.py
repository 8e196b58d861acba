"""Validation cases and benchmarks of jaxmps, run from the repository root as modules:
`python -m experiments.validation.<case>`, `python -m experiments.benchmarks.<name>`."""

# The preset of a script that names none: the paper's method, with which the commands
# recorded in docs/ ran (the library's own default is `jaxmps.core.presets.DEFAULT`).
REFERENCE_METHOD = "sun"
# The start of a tank at rest in the scripts whose recorded commands ran before it settled
# (`scenes.hydrostatic(settle=...)`): the lattice. `hydrostatic` and `tank_every_step` take
# the scene's own start; `--set settle=0` there gives the lattice.
LATTICE_START = {"settle": 0}
