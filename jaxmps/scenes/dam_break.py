"""2D dam break: a water column collapsing in a tank (Martin & Moyce 1952; Koshizuka & Oka 1996)."""

from __future__ import annotations

import math

from jaxmps.core import presets
from jaxmps.scenes._build import (
    Entry,
    Scene,
    cells_across,
    checked_numbers,
    fluid_block,
    require,
    tank_scene,
)

A_KOSHIZUKA_OKA = 0.146  # m, column width used by Koshizuka & Oka (1996)


@checked_numbers
def dam_break(
    width: float = A_KOSHIZUKA_OKA,
    height: float = 2 * A_KOSHIZUKA_OKA,
    tank_width: float = 4 * A_KOSHIZUKA_OKA,
    tank_height: float = 4 * A_KOSHIZUKA_OKA,
    l0: float | None = None,
    *,
    dt: float | None = None,
    gravity: float = 9.81,
    rho: float = 1000.0,
    nu: float = 1.0e-6,
    method: str | dict = presets.DEFAULT,
    **options,
) -> Scene:
    """Water column `width` x `height` against the left wall of an open tank.

    Default: Martin & Moyce's n^2 = 2 column (a x 2a) in a tank 4a wide and 4a high with
    a = 0.146 m, l0 = a/20. `method` is a preset of `jaxmps.core.presets` ("enhanced", the default,
    "sun" or "classic") or a dict of its keys; `options` override single keys: Config fields
    (re_density, collision, surface_beta, ...) or the parameters gamma and shift_coefficient.
    dt defaults to courant_limit l0 / (2 sqrt(g height)), the
    Ritter front speed. Raises ValueError for impossible geometry.
    """
    for name, value in (
        ("column width", width),
        ("column height", height),
        ("tank width", tank_width),
        ("tank height", tank_height),
    ):
        require(value > 0, f"{name} must be > 0, got {value}")
    require(width <= tank_width, f"the column ({width} m) is wider than the tank ({tank_width} m)")
    require(
        height <= tank_height,
        f"the column ({height} m) is higher than the tank walls ({tank_height} m)",
    )
    if l0 is None:
        l0 = width / 20
    require(l0 > 0, f"l0 must be > 0, got {l0}")
    require(
        2 * l0 <= min(width, height),
        f"l0 = {l0} m is too large: need >= 2 particles across the column ({width} x {height} m)",
    )
    nx = cells_across(width, l0, "column width")
    ny = cells_across(height, l0, "column height")
    tx = cells_across(tank_width, l0, "tank width")
    ty = cells_across(tank_height, l0, "tank height")
    obstacle = options.pop("_obstacle", None)
    blocks, meta = (), {}
    if obstacle is not None:
        ox, ow, oh = obstacle
        i0 = round(ox / l0)
        i1 = max(i0 + 1, round((ox + ow) / l0))
        j1 = max(1, round(oh / l0))
        require(i1 <= tx, "the obstacle does not fit in the tank")
        blocks = ((i0, i1, 0, j1),)
        meta = dict(obstacle=(i0 * l0, (i1 - i0) * l0, j1 * l0))
    return tank_scene(
        "dam-break" if obstacle is None else "dam-break-obstacle",
        fluid_block(0.0, 0.0, nx, ny, l0),
        (tx, ty),
        l0,
        method,
        options,
        u_ref=2 * math.sqrt(gravity * height),
        meta=dict(**meta, column_width=nx * l0, column_height=ny * l0),
        dt=dt,
        physics=dict(gravity=(0.0, -gravity), rho=rho, nu=nu),
        blocks=blocks,
    )


@checked_numbers
def dam_break_obstacle(
    width: float = A_KOSHIZUKA_OKA,
    height: float = 2 * A_KOSHIZUKA_OKA,
    tank_width: float = 4 * A_KOSHIZUKA_OKA,
    tank_height: float = 4 * A_KOSHIZUKA_OKA,
    l0: float | None = None,
    *,
    obstacle_x: float = 0.292,
    obstacle_width: float = 0.024,
    obstacle_height: float = 0.048,
    dt: float | None = None,
    gravity: float = 9.81,
    rho: float = 1000.0,
    nu: float = 1.0e-6,
    method: str | dict = presets.DEFAULT,
    **options,
) -> Scene:
    """Dam break onto a block on the floor (Koshizuka & Oka 1996; Sun et al. Fig. 1).

    Default: tank 0.584 x 0.584 m, column 0.146 x 0.292 m, obstacle 0.024 m wide x 0.048 m
    high at x = 0.292 - 0.316 m, l0 = a/20. The obstacle is rounded to whole lattice cells
    (at least one); its actual extent is in scene.meta.
    """
    require(obstacle_width > 0 and obstacle_height > 0, "obstacle sizes must be > 0")
    require(
        0 < obstacle_x and obstacle_x + obstacle_width <= tank_width,
        f"the obstacle ({obstacle_x} .. {obstacle_x + obstacle_width} m) must lie in the tank",
    )
    require(obstacle_x >= width, "the obstacle overlaps the water column")
    return dam_break(
        width,
        height,
        tank_width,
        tank_height,
        l0,
        dt=dt,
        gravity=gravity,
        rho=rho,
        nu=nu,
        method=method,
        _obstacle=(obstacle_x, obstacle_width, obstacle_height),
        **options,
    )


@checked_numbers
def dam_break_lobovsky(
    l0: float = 0.01, *, method: str | dict = presets.DEFAULT, **options
) -> Scene:
    """Lobovsky et al. (2014) dam break, H = 0.3 m: tank 1.61 m long (walls 0.6 m high),
    column 0.6 x 0.3 m. Probes: pressure on the downstream wall at y = 3, 15, 30, 80 mm
    (sensors 1-4, radius 2 l0) and water levels H1-H3 at x = 0.300, 0.865, 1.114 m."""
    from jaxmps.core.probes import LevelProbe, PressureProbe

    probes = tuple(
        PressureProbe(f"sensor{k}", 1.61, y) for k, y in enumerate((0.003, 0.015, 0.03, 0.08), 1)
    ) + tuple(LevelProbe(f"H{k}", x) for k, x in enumerate((0.300, 0.865, 1.114), 1))
    options.setdefault("probes", probes)
    scene = dam_break(0.6, 0.3, 1.61, 0.6, l0, method=method, **options)
    scene.name = "dam-break-lobovsky"
    return scene


@checked_numbers
def dam_break_zhou(l0: float = 0.02, *, method: str | dict = presets.DEFAULT, **options) -> Scene:
    """Zhou, De Kat & Buchner (1999) dam break: tank 3.22 m long (walls 1.2 m high), column
    1.2 x 0.6 m. Probes: pressure P2 on the far wall at y = 0.16 m (radius 0.045 m, the
    sensor's size) and levels H1, H2 at x = 2.725 m and 2.228 m from the column's back wall."""
    from jaxmps.core.probes import LevelProbe, PressureProbe

    probes = (
        PressureProbe("P2", 3.22, 0.16, radius=max(0.045, 2 * l0)),
        LevelProbe("H1", 2.725),
        LevelProbe("H2", 2.228),
    )
    options.setdefault("probes", probes)
    scene = dam_break(1.2, 0.6, 3.22, 1.2, l0, method=method, **options)
    scene.name = "dam-break-zhou"
    return scene


def validate(result) -> dict:
    """The Martin & Moyce (1952) surge front of a `dam_break` run: RMS of Z = front/a, raw
    and after the best time shift (`validation.dam_break_errors`)."""
    from jaxmps.post import validation

    err = validation.dam_break_errors(result)
    return {"front_vs_martin_moyce": {k: v for k, v in err.items() if k not in ("T", "Z")}}


def figures(result, out: str) -> dict[str, str]:
    """front.png: the run's Z(T) against Martin & Moyce (needs three frames or more)."""
    import os

    from jaxmps.post import plotting, validation

    if len(result.times) < 3:
        return {}
    err = validation.dam_break_errors(result)
    label = f"jaxmps l0={result.config['l0']:.4g}"
    path = os.path.join(out, "front.png")
    return {"front": plotting.front_plot([(label, err)], validation.martin_moyce(), path)}


ENTRIES = {
    "dam-break": Entry(dam_break, 0.3, validate, figures),
    "dam-break-obstacle": Entry(dam_break_obstacle, 0.4),
    "dam-break-lobovsky": Entry(dam_break_lobovsky, 1.2),
    "dam-break-zhou": Entry(dam_break_zhou, 2.0),
}
