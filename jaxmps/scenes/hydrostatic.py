"""Water at rest in an open tank: the hydrostatic pressure p = rho g (h - y) is the answer."""

from __future__ import annotations

import math

from jaxmps.core import presets
from jaxmps.driver.settle import check_steps, settled
from jaxmps.scenes._build import (
    Entry,
    Scene,
    cells_across,
    checked_numbers,
    fluid_block,
    require,
    tank_scene,
)

SETTLE_STEPS = 200  # relaxation steps to the rest state (docs/decisions.md, "A tank at rest ...")


@checked_numbers
def hydrostatic(
    width: float = 0.4,
    depth: float = 0.2,
    l0: float | None = None,
    *,
    tank_height: float | None = None,
    dt: float | None = None,
    gravity: float = 9.81,
    rho: float = 1000.0,
    nu: float = 1.0e-6,
    method: str | dict = presets.DEFAULT,
    settle: int = SETTLE_STEPS,
    **options,
) -> Scene:
    """A tank `width` wide filled to `depth`, at rest (default 0.4 m x 0.2 m, l0 = depth/20).

    The walls rise to `tank_height` (default 1.5 depth). dt defaults to
    courant_limit l0 / (2 sqrt(g depth)), as for a dam break of the same depth. `method` and
    `options` as for `dam_break`.

    The water starts at the scheme's own rest state: `settle` relaxation steps from the
    lattice (`driver.settle`), after which a step leaves it at rest; settle = 0 starts from
    the lattice, whose first step lies a tenth of rho g h below hydrostatic.
    """
    settle = check_steps(settle)
    require(width > 0, f"tank width must be > 0, got {width}")
    require(depth > 0, f"water depth must be > 0, got {depth}")
    if l0 is None:
        l0 = depth / 20
    require(l0 > 0, f"l0 must be > 0, got {l0}")
    require(
        2 * l0 <= min(width, depth),
        f"l0 = {l0} m is too large: need >= 2 particles across width and depth",
    )
    if tank_height is None:
        tank_height = round(1.5 * depth / l0) * l0
    require(
        depth <= tank_height,
        f"the water ({depth} m) is deeper than the tank is high ({tank_height} m)",
    )
    nx = cells_across(width, l0, "tank width")
    ny = cells_across(depth, l0, "water depth")
    ty = cells_across(tank_height, l0, "tank height")
    scene = tank_scene(
        "hydrostatic",
        fluid_block(0.0, 0.0, nx, ny, l0),
        (nx, ty),
        l0,
        method,
        options,
        u_ref=2 * math.sqrt(gravity * depth),
        meta=dict(depth=ny * l0),
        dt=dt,
        physics=dict(gravity=(0.0, -gravity), rho=rho, nu=nu),
    )
    scene.state = settled(scene.config, scene.params, scene.state, settle, scene.meta["u_ref"])
    scene.meta["settle"] = settle
    return scene


def validate(result) -> dict:
    """A tank at rest against p = rho g (h - y): bottom error, interior noise, worst frame,
    speeds (`validation.hydrostatic_errors`)."""
    from jaxmps.post import validation

    return {"hydrostatic": validation.hydrostatic_errors(result)}


ENTRIES = {"hydrostatic": Entry(hydrostatic, 2.0, validate)}
