"""Shared scene construction: lattices of fluid and tank particles, the assembled scene."""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from jaxmps.core import boundary, precision, probes
from jaxmps.core.config import CAPACITIES, DUMMY, FLUID, WALL, Config, StaticArray, is_real
from jaxmps.core.state import Params, State, make_params
from jaxmps.core.timestep import default_dt
from jaxmps.driver import capacities


@dataclass(frozen=True)
class Entry:
    """What the application knows of a scene besides its builder: the run length of
    `jaxmps run` without --t-end, its comparison with its reference (result -> {summary key:
    metrics}), the figures it adds (result, folder -> {name: path}), and `--set` shorthands
    (keys that are not keywords of the builder) with the function that turns them and the
    scene's command-line defaults into keywords (overrides -> keywords)."""

    build: Callable
    t_end: float
    validate: Callable | None = None
    figures: Callable | None = None
    shorthands: tuple[str, ...] = ()
    command_line: Callable | None = None


@dataclass
class Scene:
    """A runnable case: static config, initial state, parameters, kinds and metadata.

    kinds (N,) holds FLUID/WALL/DUMMY in the storage order of the state (fluid, wall, dummy).
    meta records the geometry in physical units (for plots and validation).
    """

    name: str
    config: Config
    params: Params
    state: State
    kinds: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return self.config.n_total


def require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


MAX_PARTICLES = 20_000_000  # a lattice larger than this is refused before it is made


def checked_numbers(builder: Callable) -> Callable:
    """A scene builder that refuses, by name and before anything is built, a value of one of
    its `float` parameters that is not a finite real number (a string, a bool, NaN, inf;
    None only where the default is None): the builders' own range checks then compare
    numbers."""
    signature = inspect.signature(builder)
    numbers = {
        name: p.default is None
        for name, p in signature.parameters.items()
        if p.annotation in ("float", "float | None")
    }

    @functools.wraps(builder)
    def build(*args, **kwargs):
        given = signature.bind(*args, **kwargs).arguments
        for name, optional in numbers.items():
            value = given.get(name)
            if name not in given or (value is None and optional):
                continue
            if not is_real(value):
                raise TypeError(f"{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        return builder(*args, **kwargs)

    return build


def cells_across(length: float, l0: float, what: str) -> int:
    """Number of lattice spacings in `length`, which must be a positive multiple of l0 (1e-6)."""
    require(length > 0, f"{what} must be > 0, got {length}")
    n = round(length / l0)
    require(n >= 1, f"{what} = {length} m is smaller than one particle spacing l0 = {l0} m")
    require(
        n <= MAX_PARTICLES,
        f"{what} = {length} m is {n:.3g} particle spacings l0 = {l0} m: more particles than "
        f"MAX_PARTICLES = {MAX_PARTICLES:.3g}; choose a larger l0",
    )
    require(
        abs(n * l0 - length) <= 1e-6 * max(length, l0),
        f"{what} = {length} m is not a whole number of particle spacings l0 = {l0} m "
        f"({length / l0:.4f}); choose l0 = {length}/n",
    )
    return n


def dummy_layers(re_density: float, re_laplacian: float) -> int:
    """Dummy layers behind the wall layer so that a wall particle's density support
    (re_density) and a near-wall fluid particle's Laplacian support (re_laplacian) are full."""
    rows = lambda reach: max(0, math.ceil(reach - 1e-9) - 1)  # noqa: E731  rows k l0 < reach
    return max(1, rows(re_density), rows(re_laplacian - 1.0))


def lattice_size(nx: int, ny: int, l0: float) -> None:
    """Refuse a lattice of more than MAX_PARTICLES before it is made."""
    require(
        nx * ny <= MAX_PARTICLES,
        f"l0 = {l0} m makes a lattice of {nx} x {ny} = {nx * ny:.3g} particles, more than "
        f"MAX_PARTICLES = {MAX_PARTICLES:.3g}; choose a larger l0",
    )


def fluid_block(x0: float, y0: float, nx: int, ny: int, l0: float) -> np.ndarray:
    """Cell-centred square lattice filling [x0, x0 + nx l0] x [y0, y0 + ny l0]."""
    lattice_size(nx, ny, l0)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return np.stack([x0 + (i.ravel() + 0.5) * l0, y0 + (j.ravel() + 0.5) * l0], axis=1)


def open_tank(
    nx: int, ny: int, l0: float, layers: int, blocks: tuple = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Solid particles of a tank with interior [0, nx l0] x [0, ny l0], open at the top, and
    of solid `blocks` ((i0, i1, j0, j1) lattice cells, i.e. obstacles) inside it.

    Returns (positions, layer): layer 0 is a solid particle with an open (fluid-accessible)
    lattice cell among its 8 neighbours (a wall particle), layers 1..layers-1 lie k cells
    deeper in the solid (dummy particles); deeper solid is left out. The physical wall lies
    half a spacing in front of the wall particles (x = 0, x = nx l0, y = 0 for the tank).
    """
    lattice_size(nx + 2 * layers, ny + layers, l0)
    i, j = np.meshgrid(np.arange(-layers, nx + layers), np.arange(-layers, ny), indexing="ij")
    solid = (i < 0) | (i >= nx) | (j < 0)
    for i0, i1, j0, j1 in blocks:
        solid |= (i >= i0) & (i < i1) & (j >= j0) & (j < j1)
    # Chebyshev distance (in cells) from each solid cell to the open region, by dilation
    depth = np.where(solid, -1, 0)
    reached = ~solid
    for k in range(1, layers + 1):
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= grown[:, :-1]
        grown[:, :-1] |= grown[:, 1:]
        depth = np.where(grown & ~reached, k, depth)
        reached = grown
    keep = solid & (depth >= 1)
    pos = np.stack([(i[keep] + 0.5) * l0, (j[keep] + 0.5) * l0], axis=1)
    return pos, depth[keep] - 1


def assemble_scene(
    name: str,
    fluid: np.ndarray,
    wall: np.ndarray,
    dummy: np.ndarray,
    *,
    l0: float,
    domain_lo: tuple[float, float],
    domain_hi: tuple[float, float],
    u_ref: float,
    meta: dict,
    dt: float | None = None,
    params: dict | None = None,
    fluid_velocity: np.ndarray | None = None,
    **config_overrides,
) -> Scene:
    """Order particles (fluid, wall, dummy), size capacities from the initial state, and pick
    dt = courant_limit l0 / u_ref (and the viscous limit) unless given."""
    precision.require(config_overrides.get("dtype", "float64"))
    owner, wall_dummies, normals = boundary.wall_topology(wall, dummy, len(fluid))
    box = (0.0, meta["tank_width"], 0.0, meta.get("tank_height", math.inf))
    config_overrides["probes"] = probes.resolve(config_overrides.get("probes", ()), l0, box)
    config = Config.create(
        dummy_owner=StaticArray(owner),
        wall_dummies=StaticArray(wall_dummies),
        n_fluid=len(fluid),
        n_wall=len(wall),
        n_dummy=len(dummy),
        l0=l0,
        domain_lo=tuple(float(v) for v in domain_lo),
        domain_hi=tuple(float(v) for v in domain_hi),
        **config_overrides,
    )
    position = np.concatenate([fluid, wall, dummy]).astype(config.dtype)
    kinds = np.concatenate(
        [np.full(len(fluid), FLUID), np.full(len(wall), WALL), np.full(len(dummy), DUMMY)]
    ).astype(np.int8)
    config = capacities.size(config, position)
    # a capacity the caller gave (a scene keyword, `--set`, a case file) is kept: the sizing
    # only fills in the ones left out
    config = config.replace(**{k: config_overrides[k] for k in CAPACITIES if k in config_overrides})
    p = dict(params or {})
    nu = p.get("nu", 1.0e-6)
    check_motion(p.get("motion"))
    dt_fixed = dt is not None  # a dt given fixes the step (simulate: adaptive otherwise)
    if dt is None:
        dt = default_dt(config, u_ref, nu)
    p.setdefault("dt_ref", default_dt(config, u_ref, nu))
    p_obj = make_params(dt, dtype=config.dtype, **p)
    n = config.n_total
    state = State(
        position=jnp.asarray(position),
        velocity=jnp.zeros((n, 2), config.dtype)
        if fluid_velocity is None
        else jnp.zeros((n, 2), config.dtype).at[: len(fluid)].set(fluid_velocity),
        pressure=jnp.asarray(
            hydrostatic_guess(fluid, n, l0, p.get("rho", 1000.0), p.get("gravity", (0, -9.81))),
            config.dtype,
        ),
        time=jnp.asarray(0.0, config.dtype),
        step=jnp.asarray(0, jnp.int32),
    )
    meta = dict(meta, u_ref=u_ref, dt_fixed=dt_fixed, wall_normals=normals.tolist())
    return Scene(name, config, p_obj, state, kinds, meta)


def hydrostatic_guess(fluid: np.ndarray, n: int, l0: float, rho: float, gravity) -> np.ndarray:
    """p = rho |g| (surface - y) for each fluid particle, surface = top of its lattice column
    (+ l0/2); zero for walls and dummies. A starting pressure for the first solve."""
    p = np.zeros(n)
    column = np.round(fluid[:, 0] / l0).astype(int)
    top = {}
    for c, y in zip(column, fluid[:, 1], strict=True):
        top[c] = max(top.get(c, -np.inf), y)
    surface = np.array([top[c] for c in column]) + 0.5 * l0
    p[: len(fluid)] = rho * abs(gravity[1]) * np.maximum(surface - fluid[:, 1] - 0.5 * l0, 0.0)
    return p


def check_motion(motion) -> None:
    from jaxmps.core import motion as motions

    known = (motions.Sway, motions.Heave, motions.Pitch, motions.Sampled)
    if motion is not None and not isinstance(motion, known):
        raise ValueError(
            f"motion must be one of Sway, Heave, Pitch, Sampled or None, got {motion!r}"
        )


def tank_domain(
    width: float, height: float, l0: float, layers: int, cell: float, headroom: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Domain box around a tank: the wall layers plus one cell, and `headroom` above."""
    pad = layers * l0 + cell
    return (-pad, -pad), (width + pad, height + headroom + cell)


def split_tank(pos: np.ndarray, layer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return pos[layer == 0], pos[layer > 0]


def tank_scene(
    name: str,
    fluid: np.ndarray,
    tank_cells: tuple[int, int],
    l0: float,
    method,
    options: dict,
    *,
    u_ref: float,
    meta: dict,
    dt: float | None,
    physics: dict,
    blocks: tuple = (),
    fluid_velocity: np.ndarray | None = None,
) -> Scene:
    """A scene in an open tank of tank_cells = (nx, ny) lattice cells (plus solid `blocks`):
    resolves the method preset and options, builds the wall and dummy layers the kernel radii
    need, the domain with headroom above the walls, and assembles the scene. `physics` holds
    the Params keywords (gravity, rho, nu, motion)."""
    from jaxmps.core import presets

    params, config = presets.resolve(method, options)
    re_n = config.get("re_density", 2.1)
    re_l = config.get("re_laplacian", 3.1)
    layers = 1 + dummy_layers(re_n, re_l)
    nx, ny = tank_cells
    wall_pos, layer = open_tank(nx, ny, l0, layers, blocks)
    wall, dummy = split_tank(wall_pos, layer)
    cell = (max(re_n, re_l) + config.get("skin", 0.5)) * l0
    lo, hi = tank_domain(nx * l0, ny * l0, l0, layers, cell, headroom=0.5 * ny * l0)
    return assemble_scene(
        name,
        fluid,
        wall,
        dummy,
        l0=l0,
        domain_lo=lo,
        domain_hi=hi,
        u_ref=u_ref,
        meta=dict(meta, tank_width=nx * l0, tank_height=ny * l0),
        dt=dt,
        params=dict(physics, **params),
        fluid_velocity=fluid_velocity,
        **config,
    )
