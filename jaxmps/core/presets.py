"""Method presets: dictionaries of scene keyword arguments (Config switches and Params).

    scenes.dam_break(l0=..., **presets.sun())

- `classic()`: Koshizuka & Oka (1996) as in the textbook code: density source with
  gamma = 0.2, dummy walls outside the PPE, no shifting, traditional cell link, collisions on.
- `sun()`: all four modifications of Sun, Djidjeli, Xing, Cheng & Javed: mixed source
  (velocity divergence plus density deviation at the start of the step), Neumann walls,
  particle shifting and the fine cell link.
- `enhanced()`: sun with three corrections and a surface set, one setting for every scene:
  a pairwise artificial viscosity on every pair of fluid neighbours (Monaghan 1992, in the
  form of the delta-SPH viscous term of Antuono et al. 2010; `step.artificial_viscosity`,
  alpha = 2.5), which damps the growing lattice modes behind the pressure flips of a tank at
  rest; the gradient correction (Khayyer & Gotoh 2011;
  `operators.corrective_matrix`), whose gradient is exact for a linear pressure on a
  disordered lattice; the extrapolated free surface (`pressure.surface_pressure`), which
  puts on the surface rows the pressure l0/2 inside the water; and a free-surface set that
  also flags one-sided supports (the neighbour-distribution test of Khayyer, Gotoh & Shao
  2009, a = 0.5) and takes in its rows continuously (`surface_blend` = 0.1,
  `pressure.surface_weight`). The measurements behind each: docs/decisions.md.
"""

from __future__ import annotations

# settings that belong to a switch (used when one modification is switched on alone)
DEPENDS = {
    "source": ("gamma", "density_reference"),
    "shifting": ("shift_coefficient",),
    "artificial_viscosity": ("av_walls", "av_pairs", "av_alpha"),
}


def classic() -> dict:
    """Koshizuka & Oka (1996), textbook relaxation gamma = 0.2."""
    return dict(
        source="density",
        gamma=0.2,
        wall_condition="classic",
        shifting=False,
        shift_coefficient=0.0,
        neighbor_search="cell",
        collision=True,
    )


def sun() -> dict:
    """All four modifications (see the module docstring; docs/validation.md, ablation). A
    tank at rest grows a lattice mode under it and its pressure flips in bursts
    (docs/decisions.md, "The growing mode of a tank at rest"); `enhanced` is the default."""
    return dict(
        source="mixed",
        gamma=0.1,
        density_reference="start",
        wall_condition="neumann",
        shifting=True,
        shift_coefficient=0.01,
        neighbor_search="fine",
        collision=True,
    )


def enhanced() -> dict:
    """sun, with the artificial viscosity on all fluid pairs at alpha = 2.5, the gradient
    correction, the extrapolated free surface, the neighbour-distribution test at a = 0.5
    and the surface blend at w = 0.1 (see the module docstring)."""
    return dict(
        sun(),
        artificial_viscosity=True,
        av_walls=False,
        av_pairs="all",
        av_alpha=2.5,
        gradient_correction=True,
        free_surface="extrapolated",
        surface_asymmetry=0.5,
        surface_blend=0.1,
    )


PRESETS = {"classic": classic, "sun": sun, "enhanced": enhanced}
# the preset of a scene, case file or command that names none: the one whose tank at rest
# stays quiet (docs/decisions.md, "Enhanced is the default preset")
DEFAULT = "enhanced"
PARAM_KEYS = ("gamma", "shift_coefficient", "av_alpha")


def resolve(method: str | dict, overrides: dict) -> tuple[dict, dict]:
    """(params, config) keyword arguments: the preset `method` (a name or a dict), then the
    explicit `overrides` on top. Unknown preset names are refused."""
    if isinstance(method, str):
        if method not in PRESETS:
            raise ValueError(f"unknown method {method!r}; choose one of {sorted(PRESETS)}")
        method = PRESETS[method]()
    merged = {**method, **overrides}
    params = {k: merged.pop(k) for k in PARAM_KEYS if k in merged}
    return params, merged
