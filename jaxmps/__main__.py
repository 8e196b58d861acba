"""`python -m jaxmps`: the `jaxmps` command, with its exit status."""

from jaxmps.app.cli import main

raise SystemExit(main())
