"""Validation cases and benchmarks of jaxmps, run from the repository root as modules:
`python -m experiments.validation.<case>`, `python -m experiments.benchmarks.<name>`."""
