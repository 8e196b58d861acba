"""`python -m jaxmps`: the `jaxmps` command."""

from jaxmps.app.cli import main

main()
