"""The application: the `jaxmps` command, TOML case files and calibration against records."""
