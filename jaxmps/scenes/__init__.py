"""Scene builders: each returns a `Scene` (static config, initial state, parameters)."""

from collections.abc import Callable

from jaxmps.scenes import dam_break as _dam_break
from jaxmps.scenes import hydrostatic as _hydrostatic
from jaxmps.scenes import sloshing as _sloshing
from jaxmps.scenes._build import Entry, Scene
from jaxmps.scenes.dam_break import (
    dam_break,
    dam_break_lobovsky,
    dam_break_obstacle,
    dam_break_zhou,
)
from jaxmps.scenes.hydrostatic import hydrostatic
from jaxmps.scenes.sloshing import natural_frequency, sloshing

# every scene by the name the CLI, case files and results use
CATALOGUE: dict[str, Entry] = {**_dam_break.ENTRIES, **_hydrostatic.ENTRIES, **_sloshing.ENTRIES}
SCENES: dict[str, Callable] = {name: entry.build for name, entry in CATALOGUE.items()}


def validate(result) -> dict:
    """The scene's own comparison of `result` with its reference ({} for a scene without
    one): the summary entries `jaxmps run` writes."""
    entry = CATALOGUE.get(result.scene)
    return entry.validate(result) if entry and entry.validate else {}


def figures(result, out: str) -> dict[str, str]:
    """The figures the scene of `result` adds to the common ones, written into `out`."""
    entry = CATALOGUE.get(result.scene)
    return entry.figures(result, out) if entry and entry.figures else {}


def default_t_end(name: str) -> float:
    """The run length of `jaxmps run NAME` without --t-end [s]."""
    return CATALOGUE[name].t_end


def shorthands(name: str) -> tuple[str, ...]:
    """The `--set` keys of scene `name` that are not keywords of its builder."""
    return CATALOGUE[name].shorthands


def command_line(name: str, overrides: dict) -> dict:
    """The builder's keywords from `--set` overrides, with the scene's command-line defaults
    (sloshing: a sway at the first natural period and its gauges)."""
    entry = CATALOGUE[name]
    return entry.command_line(overrides) if entry.command_line else overrides


__all__ = [
    "validate",
    "figures",
    "default_t_end",
    "shorthands",
    "command_line",
    "CATALOGUE",
    "Entry",
    "Scene",
    "SCENES",
    "dam_break",
    "dam_break_obstacle",
    "dam_break_lobovsky",
    "dam_break_zhou",
    "hydrostatic",
    "sloshing",
    "natural_frequency",
]
