"""Static configuration: everything that changes what is compiled.

A `Config` is a frozen, hashable dataclass passed to `jax.jit` as a static argument. Sizes
(particle counts, capacities, grid), radii and method switches live here; numbers that one may
want to differentiate or change without recompiling (time step, gravity, density, viscosity,
the source relaxation gamma) live in `jaxmps.core.state.Params`.

Particles are stored in a fixed order: fluid first, then wall, then dummy wall. The counts are
static, so the step slices instead of masking: fluid rows are [0, n_fluid), the particles that
carry a pressure unknown ("active") are [0, n_fluid + n_wall), and dummy particles (which only
complete the number density near walls) come last.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from jaxmps.core import kernels

FLUID = 0
WALL = 1
DUMMY = 2
# capacities that are None (not used) unless a scene sets them
OPTIONAL_CAPACITIES = ("ppe_neighbors", "near_neighbors")
CAPACITIES = ("row_capacity", "max_neighbors", *OPTIONAL_CAPACITIES)  # what the driver grows
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}
MULTIGRID_FROM = 1000  # active particles from which preconditioner="auto" picks multigrid


class StaticArray:
    """An immutable NumPy array that can live in a static (hashable) configuration.

    Used for the fixed wall topology (which dummy belongs to which wall particle): it changes
    what is compiled exactly as the particle counts do. Hash and equality are by content.
    """

    def __init__(self, array) -> None:
        self.array = np.array(array)
        self.array.flags.writeable = False
        digest = hashlib.sha1(self.array.tobytes()).hexdigest()
        self._key = (self.array.shape, self.array.dtype.str, digest)

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, StaticArray) and self._key == other._key

    def __repr__(self) -> str:
        return f"StaticArray(shape={self.array.shape}, dtype={self.array.dtype})"

    def __deepcopy__(self, memo) -> StaticArray:
        return self


def _refuse(problems: list[str]) -> None:
    if problems:
        raise ValueError("invalid Config: " + "; ".join(problems))


_KINDS = {
    "float": (lambda v: is_real(v), "a number"),
    "int": (lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool), "an int"),
    "bool": (lambda v: isinstance(v, (bool, np.bool_)), "true or false"),
    "str": (lambda v: isinstance(v, str), "a string"),
}


def is_real(v) -> bool:
    """An int or float (NumPy's too), not a bool: a number a user may give for a setting."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_types(part) -> None:
    """Refuse, by name, a field whose value is not of its declared kind (a string where a
    number belongs, say), before any range check compares it."""
    problems = []
    for f in dataclasses.fields(part):
        kind, optional = f.type.removesuffix(" | None"), f.type.endswith(" | None")
        value = getattr(part, f.name)
        if kind not in _KINDS or (optional and value is None):
            continue
        accepts, words = _KINDS[kind]
        if not accepts(value):
            problems.append(f"{f.name} must be {words}, got {value!r}")
    if problems:
        raise TypeError("invalid Config: " + "; ".join(problems))


def _choices(part, choices: dict[str, tuple]) -> list[str]:
    return [
        f"{name} must be one of {allowed}, got {getattr(part, name)!r}"
        for name, allowed in choices.items()
        if getattr(part, name) not in allowed
    ]


@dataclass(frozen=True)
class Method:
    """The physics switches of the MPS step, what a preset sets (a part of `Config`).

    Attributes (lengths in units of l0 where the name says so):
        re_density: radius for number density and gradient, in units of l0 (2.1).
        re_laplacian: radius for the Laplacian, in units of l0 (3.1).
        surface_beta: free surface where n* < beta n0 (0.97).
        surface_asymmetry: 0 (off), or a fraction a in (0, 1): a fluid particle whose
            support is one-sided, |sum_j w_ij r_ij| > a m_s l0 (m_s the first moment of a
            particle on a flat lattice surface, kernels.surface_moment), is a free-surface
            particle too where beta n0 <= n* < n0 (pressure.free_surface).
        surface_count: 0 (off), or a fraction c in (0, 1): a particle with n* < beta n0 is
            a free-surface particle only if it also has fewer than c N0 neighbours within
            re_density (N0 those of the initial lattice): the neighbour-count test of Lee,
            Park, Kim & Hwang (2011, CMAME 200:1113), which keeps an interior particle with
            a dip of n* off the surface (pressure.free_surface; 0.85 in PolyMPS, which
            implements the test).
        clip_negative_pressure: set p = max(p, 0) after the PPE (classic MPS).
        free_surface: how a free-surface fluid particle (n* < beta n0) enters the PPE.
            "particle": p = 0 at the particle (a Dirichlet row, Koshizuka & Oka 1996).
            "ghost": p = 0 on the surface l0/2 beyond the particle, reached by a linear
            extrapolation into its missing neighbours, after the symmetric ghost-fluid
            Dirichlet condition of Gibou, Fedkiw, Cheng & Kang (2002, J. Comput. Phys.
            176:205): the particle keeps its unknown, and its row gains the diagonal
            c a_i p_i, a_i = (2/l0) |m_i|, m_i = -sum_j w_ij r_ij (the first moment of the
            missing neighbours, pressure.ghost_weight). The row stays symmetric and
            diagonally dominant (SPD). Its source loses the density term (the deficit of n
            there is the truncated support), and its gradient takes p^_i = 0 (the air).
            "extrapolated": a Dirichlet row that holds the pressure the particle has l0/2
            below the water's surface, p_s = -(l0/2) n_s . <grad p^n>_s (the step's
            previous pressure, outward normal n_s = m_s/|m_s|, m_s = -sum_j w_sj r_sj;
            not below 0): the particle surface without its offset of rho |f| l0/2
            (pressure.surface_pressure).
        surface_blend: 0 (off), or a width w in (0, 1): the edge of the free-surface set
            enters the PPE continuously. A particle flagged by a margin below w (n* above
            (beta - w) n0 by the density test, |m| below (a + w) m_s by the
            neighbour-distribution test) keeps its unknown, held towards its surface value
            by a penalty that grows from 0 at the threshold to a Dirichlet row at the
            margin w (pressure.surface_weight), so a particle that crosses a threshold
            does not switch its pressure in one step; the set of flagged particles is
            unchanged.
        surface_depth: the depth at which "extrapolated" puts a surface particle below the
            water's surface: "half" (l0/2, a particle of a flat surface row) or "moment"
            (the depth delta at which a continuous support lacks the particle's first
            moment |m_s|, scaled so that a flat surface row sits at l0/2,
            kernels.half_space_moment): a particle under a gap of the surface row, or one
            the neighbour-distribution test flags, then holds the pressure of its depth.
        collision: the classic pairwise collision safeguard on/off.
        collision_distance: in units of l0; approaching pairs closer than this collide (0.5).
        collision_restitution: coefficient of restitution e of that collision (0.2).
        dynamic_stabilisation: the dynamic stabilisation (DS) of Tsuruta, Khayyer & Gotoh
            (2013, Comput. Fluids 82:158) after the pressure correction (step.stabilise).
        ds_distance: in units of l0; DS acts on pairs closer than this (d_DS / l0).
        artificial_viscosity: a pairwise artificial viscosity after Monaghan (1992, Annu.
            Rev. Astron. Astrophys. 30:543), in the explicit part, on the pairs av_pairs
            names (step.artificial_viscosity; coefficient Params.av_alpha, velocity scale
            sqrt(|g| l0)).
        av_walls: the artificial viscosity counts wall and dummy neighbours (at their own
            velocity) as well as fluid ones (off: fluid pairs only; with the walls the
            floor drags a dam break).
        av_reconstruction: the artificial viscosity acts on the part of each pair's velocity
            difference that the linear part of the flow does not explain, u_ij - (G_i + G_j)
            r_ij / 2 with the corrected velocity gradient G (step.artificial_viscosity).
        av_pairs: the pairs the artificial viscosity acts on: "approaching" (Monaghan 1992)
            or "all" (the delta-SPH form; step.artificial_viscosity).
        pressure_gradient: the form of the pressure gradient. "standard": d/n0 sum_j
            (p_j - p^_i) r_ij/|r_ij|^2 w_ij (Koshizuka & Oka 1996). "cmps": the
            momentum-conserving form of Khayyer & Gotoh (2008, Coastal Eng. J. 50:179),
            d/n0 sum_j (p_i + p_j - p^_i - p^_j) r_ij/|r_ij|^2 w_ij, each p^ the minimum of
            its own support: a pair's forces on i and j are equal and opposite
            (operators.pressure_gradient).
        gradient_correction: the pressure gradient with the corrective matrix of Khayyer &
            Gotoh (2011, J. Comput. Phys. 230:3093), exact for a linear pressure on any
            arrangement of neighbours (operators.corrective_matrix): the gradient error of
            a disordered lattice drives the slow currents of a tank at rest.
        divergence_correction: the velocity divergence of the mixed source with the same
            corrective matrix (operators.divergence): exact for a linear velocity on the
            truncated supports under the free surface.
        laplacian: the Laplacian of the PPE and the viscous term. "standard": 2d/(lambda0 n0)
            sum_j (f_j - f_i) w_ij. "hl": the higher-order Laplacian of Khayyer & Gotoh
            (2010, Appl. Ocean Res. 32:124), 1/n0 sum_j (w''(r_ij) - w'(r_ij)/r_ij)
            (f_j - f_i), = 1/n0 sum_j 3 re/r_ij^3 (f_j - f_i) for w = re/r - 1 (2-D; n0 of
            re_laplacian; kernels.laplacian_weight).
        compressibility: kappa [1/Pa] in the PPE diagonal term kappa rho/dt^2 p (keeps the
            system definite for an isolated splash; 0.45e-9 is water).
        source: PPE source term. "density": gamma rho/dt^2 (n* - n0)/n0 (Koshizuka & Oka);
            "mixed": rho/dt div(u*) - gamma rho/dt^2 (n_ref - n0)/n0 from the discrete
            continuity equation (Sun et al.; see pressure.mixed_source);
            "hs": the higher-order source of Khayyer & Gotoh (2009), rho/(n0 dt) Dn*/Dt,
            the time derivative of the number density under u* (operators.density_rate);
            "ecs": hs with the error-compensating terms of Khayyer & Gotoh (2011, J. Comput.
            Phys. 230:3093; pressure.ecs_source).
        density_reference: n_ref of the mixed source: "start" (n^k, at the start of the step)
            or "star" (n* after the explicit move).
        wall_condition: "classic" (dummy particles outside the PPE) or "neumann" (dummy
            pressures follow their wall particle by n.grad p = rho n.(g - U'), see boundary.py).
        shifting: particle position shifting after each step (shifting.py) on/off.
        shift_limit: the largest shift of one step, in units of l0.
        shift_surface: free-surface particles shift too, along the surface only (Lind et
            al. 2012); off, they stay where the correction put them (shifting.py).
        neighbor_search: "cell" (traditional cell link: cells of size r_s = (re + skin) l0,
            3 x 3 block) or "fine" (Sun et al.: cells of size l0, only the cells a circle of
            radius r_s can touch).
    """

    re_density: float = 2.1
    re_laplacian: float = 3.1
    surface_beta: float = 0.97
    surface_asymmetry: float = 0.0
    surface_count: float = 0.0
    surface_blend: float = 0.0
    clip_negative_pressure: bool = True
    free_surface: str = "particle"
    surface_depth: str = "half"
    collision: bool = True
    collision_distance: float = 0.5
    collision_restitution: float = 0.2
    dynamic_stabilisation: bool = False
    ds_distance: float = 0.9
    artificial_viscosity: bool = False
    av_walls: bool = False
    av_pairs: str = "approaching"
    av_reconstruction: bool = False
    pressure_gradient: str = "standard"
    gradient_correction: bool = False
    divergence_correction: bool = False
    laplacian: str = "standard"
    compressibility: float = 0.45e-9
    source: str = "density"
    density_reference: str = "start"
    wall_condition: str = "classic"
    shifting: bool = False
    shift_limit: float = 0.2
    shift_surface: bool = False
    neighbor_search: str = "cell"

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        if not (0 < self.re_density and 0 < self.re_laplacian):
            problems.append("re_density and re_laplacian must be > 0 (in units of l0)")
        if not 0 < self.surface_beta < 1:
            problems.append(f"surface_beta must lie in (0, 1), got {self.surface_beta}")
        if not 0 <= self.surface_asymmetry < 1:
            problems.append(
                f"surface_asymmetry must lie in [0, 1) (0: off), got {self.surface_asymmetry}"
            )
        if not 0 <= self.surface_count < 1:
            problems.append(
                f"surface_count must lie in [0, 1) (0: off; Lee et al. 0.85), "
                f"got {self.surface_count}"
            )
        if not 0 <= self.surface_blend < 1:
            problems.append(f"surface_blend must lie in [0, 1) (0: off), got {self.surface_blend}")
        if self.surface_blend > 0 and self.free_surface == "ghost":
            problems.append(
                "surface_blend holds rows towards a Dirichlet value, which the ghost free "
                "surface does not have: use another free_surface or surface_blend=0"
            )
        if not self.collision_distance > 0:
            problems.append(
                f"collision_distance must be > 0 (units of l0), got {self.collision_distance}"
            )
        if not 0 <= self.collision_restitution <= 1:
            problems.append(
                f"collision_restitution must lie in [0, 1], got {self.collision_restitution}"
            )
        if not self.compressibility >= 0:
            problems.append(f"compressibility must be >= 0 [1/Pa], got {self.compressibility}")
        if not 0 < self.shift_limit <= 0.5:
            problems.append(
                f"shift_limit must lie in (0, 0.5] (units of l0), got {self.shift_limit}"
            )
        if not 0 < self.ds_distance <= 1.5:
            problems.append(
                f"ds_distance must lie in (0, 1.5] (units of l0), got {self.ds_distance}"
            )
        choices = {
            "source": ("density", "mixed", "hs", "ecs"),
            "laplacian": ("standard", "hl"),
            "pressure_gradient": ("standard", "cmps"),
            "av_pairs": ("approaching", "all"),
            "density_reference": ("start", "star"),
            "wall_condition": ("classic", "neumann"),
            "free_surface": ("particle", "ghost", "extrapolated"),
            "surface_depth": ("half", "moment"),
            "neighbor_search": ("cell", "fine"),
        }
        if self.pressure_gradient == "cmps" and self.gradient_correction:
            problems.append(
                "the gradient correction acts on the standard gradient's Taylor part, which "
                "the cmps form does not have: use pressure_gradient='standard' or "
                "gradient_correction=False"
            )
        if self.surface_depth != "half" and self.free_surface != "extrapolated":
            problems.append(
                f"surface_depth={self.surface_depth!r} places the surface values of "
                "free_surface='extrapolated'; set that too, or leave surface_depth='half'"
            )
        if self.laplacian == "hl" and self.free_surface == "ghost":
            problems.append(
                "the ghost free surface is built on the standard Laplacian: use "
                "laplacian='standard' or another free_surface"
            )
        _refuse(problems + _choices(self, choices))


@dataclass(frozen=True)
class Search:
    """How the neighbour search runs: its skin, look-ahead and blocks (a part of `Config`).

    Attributes (lengths in units of l0 where the name says so):
        skin: extra search radius in units of l0. The search at x^n serves the whole step
            while no particle moves more than skin/2 (the step searches again otherwise).
        search_lead: a search looks ahead, at x + tau u with tau = search_lead (skin/2) l0 /
            max|u| (the fastest fluid particle searched search_lead skin/2 ahead of itself),
            so a particle moving straight stays within skin/2 of where it was searched
            (1 + search_lead) times as long; 0 searches at x; below 1 (at 1 the fastest
            particle starts on the edge of its skin/2 ball). 0.5: fewer searches late in a
            dam break (docs/decisions.md).
        block_size: particles per block in the neighbour search (cache locality on CPU,
            docs/decisions.md).
    """

    skin: float = 0.5
    search_lead: float = 0.5
    block_size: int = 4096

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        if self.skin < 0:
            problems.append(f"skin must be >= 0, got {self.skin}")
        if not 0 <= self.search_lead < 1:  # at 1 the fastest particle starts on the edge
            problems.append(f"search_lead must lie in [0, 1), got {self.search_lead}")
        if self.block_size < 1:
            problems.append(f"block_size must be >= 1, got {self.block_size}")
        _refuse(problems)


@dataclass(frozen=True)
class Capacity:
    """The static capacities of the tables, grown by the driver on overflow (a part of `Config`).

    Attributes (lengths in units of l0 where the name says so):
        max_neighbors: K, columns of the neighbour table.
        ppe_neighbors: columns of the PPE matrix rows (None: K). The table holds the
            neighbours within (re + skin) l0; a PPE row couples only those within
            re_laplacian l0 (28 on the square lattice against K = 49), so the assembly packs
            them into this many columns and the CG matvecs and the multigrid build walk
            fewer (an overflow is the PPE_OVERFLOW flag, grown by the driver like K).
        near_neighbors: columns of the near table (None: K, no separate table). The passes
            at re_density (number density, divergence, pressure gradient, collision,
            shifting) need only the neighbours within (re_density + skin) l0: 20 on the
            square lattice against K = 49. Each search packs those into this many columns,
            valid for the same skin/2 as the table itself (an overflow is the
            NEAR_OVERFLOW flag, grown by the driver like K).
        row_capacity: particles one row range of the search stencil may hold (three adjacent
            cells for "cell"; the longest row for "fine", shorter rows get a proportional share).
    """

    max_neighbors: int = 64
    ppe_neighbors: int | None = None
    near_neighbors: int | None = None
    row_capacity: int = 64

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        if self.max_neighbors < 1 or self.row_capacity < 1:
            problems.append("max_neighbors and row_capacity must be >= 1")
        if self.ppe_neighbors is not None and self.ppe_neighbors < 1:
            problems.append(f"ppe_neighbors must be >= 1 or None, got {self.ppe_neighbors}")
        if self.near_neighbors is not None and self.near_neighbors < 1:
            problems.append(f"near_neighbors must be >= 1 or None, got {self.near_neighbors}")
        _refuse(problems)


@dataclass(frozen=True)
class PPE:
    """The PPE solver: conjugate gradients and its preconditioner (a part of `Config`).

    Attributes (lengths in units of l0 where the name says so):
        cg_tol: relative residual ||b - A p|| <= cg_tol ||b||; None picks 1e-8 (float64) or
            1e-5 (float32).
        cg_maxiter: iteration cap of the PPE solve.
        solver: the PPE's conjugate gradients: "pcg" (pressure.pcg: reports its iterations
            and residual every step) or "jax" (jax.scipy.sparse.linalg.cg with the same
        preconditioner: of the PPE's CG: "multigrid" (one V-cycle of a geometric-aggregation
            hierarchy, jaxmps.core.multigrid: ~18-26 iterations from 1k to 80k fluid particles),
            "jacobi" (diagonal: iterations grow like the depth in particles, 75 at 1k, 160 at
            5k, 300 at 20k) or "auto" (multigrid from MULTIGRID_FROM active particles on;
            below it multigrid's longer compile outweighs what it saves, docs/decisions.md).
        mg_cell: size of the first coarse cells, in units of l0 (>= re_laplacian keeps
            every MPS coupling inside the 3 x 3 coarse stencil; longer ones are lumped).
            Smaller cells take fewer CG iterations and dearer ones (docs/decisions.md).
        mg_coarsest: coarsen by 2 x 2 until at most this many cells, then solve densely.
        mg_omega: damping of the multigrid's Jacobi smoothing (0 < omega <= 1).
        mg_sweeps: smoothing sweeps before and after each coarse-grid correction on the grid
            levels (one on the particles).
        mg_overcorrection: factor alpha on every coarse-grid correction, x += alpha P e.
            The piecewise-constant P of unsmoothed aggregation overestimates the energy of
            smooth errors (A_1 = P^T A P is too stiff), so the Galerkin correction (alpha = 1)
            comes out too small. Any alpha > 0 keeps the V-cycle symmetric positive definite
            (1.6: docs/decisions.md).
        mg_reuse: in a rollout, the most steps one multigrid preconditioner serves (1: built
            every step). It is built again sooner whenever the free surface, i.e. the set of
            PPE unknowns, changes: any SPD preconditioner leaves CG's solution unchanged, but
            one whose Dirichlet rows are not the system's mismatches their diagonals by ~1e8
            and CG slows down several times (docs/decisions.md).
    """

    cg_tol: float | None = None
    cg_maxiter: int = 2000
    solver: str = "pcg"
    preconditioner: str = "auto"
    mg_cell: float = 5.0
    mg_coarsest: int = 64
    mg_omega: float = 0.9
    mg_sweeps: int = 1
    mg_overcorrection: float = 1.6
    mg_reuse: int = 10

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        if self.cg_tol is not None and not 0 < self.cg_tol < 1:
            problems.append(f"cg_tol must lie in (0, 1) or be None, got {self.cg_tol}")
        if self.cg_maxiter < 1:
            problems.append(f"cg_maxiter must be >= 1, got {self.cg_maxiter}")
        if not self.mg_cell >= 1:
            problems.append(f"mg_cell must be >= 1 (units of l0), got {self.mg_cell}")
        if self.mg_reuse < 1:
            problems.append(f"mg_reuse must be >= 1 (steps), got {self.mg_reuse}")
        if not 0 < self.mg_omega <= 1 or self.mg_sweeps < 1 or self.mg_coarsest < 1:
            problems.append("mg_omega must lie in (0, 1], mg_sweeps and mg_coarsest be >= 1")
        if not self.mg_overcorrection > 0:
            problems.append(f"mg_overcorrection must be > 0, got {self.mg_overcorrection}")
        choices = {"preconditioner": ("auto", "jacobi", "multigrid"), "solver": ("pcg", "jax")}
        _refuse(problems + _choices(self, choices))


@dataclass(frozen=True)
class Limits:
    """The limits a run is checked against (a part of `Config`).

    Attributes (lengths in units of l0 where the name says so):
        courant_limit: C in u_max dt / l0 <= C, checked before the run and monitored.
        escape_limit: the fraction of the fluid that may leave the cell grid before the run
            stops (0.01). A fluid particle that leaves it (a splash over the walls) is parked
        adaptive_dt: the step size follows the flow (`timestep.next_dt`: Courant number of
            the actual u_max, force limit, viscous limit, growth bound) instead of params.dt;
            `simulate` and the CLI switch it on unless a dt is given.
        force_limit: C_f in dt <= C_f sqrt(l0 / a_max) of the adaptive step (0.25).
        max_dt_ratio: the adaptive step's ceiling in units of the scene's Courant step
            Params.dt_ref (1: never longer than the fixed step; the pressure noise of a
            tank at rest grows with dt, docs/decisions.md).
    """

    courant_limit: float = 0.2
    escape_limit: float = 0.01
    adaptive_dt: bool = False
    force_limit: float = 0.25
    max_dt_ratio: float = 1.0

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        # ranges in which a step is neither absurdly short (a run that never ends) nor one
        # that carries a particle past its neighbours
        for name, lo, hi in (
            ("courant_limit", 1e-3, 1.0),
            ("force_limit", 1e-3, 10.0),
            ("max_dt_ratio", 1e-3, 100.0),
        ):
            if not lo <= getattr(self, name) <= hi:
                problems.append(f"{name} must lie in [{lo:g}, {hi:g}], got {getattr(self, name)}")
        if not 0 <= self.escape_limit < 1:
            problems.append(f"escape_limit must lie in [0, 1) (a fraction): {self.escape_limit}")
        _refuse(problems)


PARTS = {"method": Method, "search": Search, "capacity": Capacity, "ppe": PPE, "limits": Limits}
# the part each setting lives in, by the setting's own name (case files, --set, replace)
PART_OF = {f.name: part for part, cls in PARTS.items() for f in dataclasses.fields(cls)}
# the flat keys in the order result files store them
FLAT_KEYS = (
    "n_fluid",
    "n_wall",
    "n_dummy",
    "l0",
    "domain_lo",
    "domain_hi",
    "re_density",
    "re_laplacian",
    "skin",
    "search_lead",
    "max_neighbors",
    "ppe_neighbors",
    "near_neighbors",
    "row_capacity",
    "neighbor_search",
    "surface_beta",
    "surface_asymmetry",
    "surface_count",
    "surface_blend",
    "clip_negative_pressure",
    "free_surface",
    "surface_depth",
    "escape_limit",
    "collision",
    "collision_distance",
    "collision_restitution",
    "dynamic_stabilisation",
    "ds_distance",
    "artificial_viscosity",
    "av_walls",
    "av_pairs",
    "av_reconstruction",
    "pressure_gradient",
    "gradient_correction",
    "divergence_correction",
    "laplacian",
    "compressibility",
    "cg_tol",
    "cg_maxiter",
    "solver",
    "preconditioner",
    "mg_cell",
    "mg_coarsest",
    "mg_omega",
    "mg_sweeps",
    "mg_overcorrection",
    "mg_reuse",
    "courant_limit",
    "source",
    "density_reference",
    "wall_condition",
    "shifting",
    "shift_limit",
    "shift_surface",
    "probes",
    "dummy_owner",
    "wall_dummies",
    "dtype",
    "block_size",
    "adaptive_dt",
    "force_limit",
    "max_dt_ratio",
)


def default(key: str):
    """The default of a setting or top-level field by its flat name."""
    cls = PARTS[PART_OF[key]] if key in PART_OF else Config
    return next(f.default for f in dataclasses.fields(cls) if f.name == key)


def _route(changes: dict) -> tuple[dict, dict[str, dict]]:
    """Split flat keyword arguments into the top-level fields and each part's."""
    top, parts = {}, {}
    for key, value in changes.items():
        if key in PART_OF:
            parts.setdefault(PART_OF[key], {})[key] = value
        else:
            top[key] = value
    return top, parts


@dataclass(frozen=True)
class Config:
    """Static configuration of one scene: what the scene built (particle counts, spacing,
    domain, probes, wall topology, precision) at the top, the settings in five parts.

    Attributes (lengths in metres unless the name says "in units of l0"):
        n_fluid, n_wall, n_dummy: particle counts (fluid first, then wall, then dummy).
        l0: initial particle spacing.
        domain_lo, domain_hi: the box the cell grid covers; a particle outside is an error.
        probes: pressure and level gauges (jaxmps.core.probes), measured after every step.
        dummy_owner: (n_dummy,) index of the wall particle each dummy belongs to (its pressure
            follows that wall particle's under the Neumann condition); set by the scene.
        wall_dummies: (n_wall, L) indices of each wall particle's dummies, -1 padded.
        dtype: "float64" or "float32".
        method: the physics switches (`Method`): kernels' radii, source, walls, free surface,
            shifting, collisions, neighbour search; what a preset sets.
        search: how the neighbour search runs (`Search`).
        capacity: the static table capacities the driver grows (`Capacity`).
        ppe: the PPE's conjugate gradients and preconditioner (`PPE`).
        limits: the Courant and escape limits a run is checked against (`Limits`).

    A setting is named by its own name wherever it lives: `Config.create(n_fluid=..., ...,
    shifting=True)` and `config.replace(max_neighbors=80)` route each key to its part, and
    `to_dict()` is flat (the form case files, `--set` and result files use).
    """

    n_fluid: int
    n_wall: int
    n_dummy: int
    l0: float
    domain_lo: tuple[float, float]
    domain_hi: tuple[float, float]
    probes: tuple = ()
    dummy_owner: StaticArray | None = None
    wall_dummies: StaticArray | None = None
    dtype: str = "float64"
    method: Method = Method()
    search: Search = Search()
    capacity: Capacity = Capacity()
    ppe: PPE = PPE()
    limits: Limits = Limits()

    def __post_init__(self) -> None:
        _check_types(self)
        problems = []
        if min(self.n_fluid, self.n_wall, self.n_dummy) < 0 or self.n_fluid == 0:
            problems.append("particle counts must be >= 0 with at least one fluid particle")
        if not self.l0 > 0:
            problems.append(f"l0 must be > 0, got {self.l0}")
        if self.dtype not in ("float64", "float32"):
            problems.append(f"dtype must be 'float64' or 'float32', got {self.dtype!r}")
        if any(h <= l for l, h in zip(self.domain_lo, self.domain_hi, strict=True)):
            problems.append(f"empty domain {self.domain_lo} .. {self.domain_hi}")
        wall = self.method.wall_condition
        if wall == "neumann" and self.n_dummy and self.dummy_owner is None:
            problems.append("wall_condition='neumann' needs the wall topology (dummy_owner)")
        if self.method.laplacian == "hl" and len(self.domain_lo) != 2:
            problems.append("laplacian='hl' is the 2-D form of Khayyer & Gotoh (2010)")
        _refuse(problems)

    @classmethod
    def create(cls, **settings) -> Config:
        """A Config from flat keyword arguments: the top-level fields and any setting of a
        part by its own name."""
        top, parts = _route(settings)
        return cls(**top, **{name: PARTS[name](**kw) for name, kw in parts.items()})

    # derived constants ---------------------------------------------------------------
    @property
    def n_active(self) -> int:
        """Particles with a pressure unknown: fluid and wall."""
        return self.n_fluid + self.n_wall

    @property
    def multigrid(self) -> bool:
        """Whether the PPE is preconditioned by multigrid (see `preconditioner`)."""
        if self.ppe.preconditioner == "auto":
            return self.n_active >= MULTIGRID_FROM
        return self.ppe.preconditioner == "multigrid"

    @property
    def dim(self) -> int:
        """Number of space dimensions d: the components of the domain's corners (2)."""
        return len(self.domain_lo)

    @property
    def n_total(self) -> int:
        return self.n_fluid + self.n_wall + self.n_dummy

    @property
    def n0(self) -> float:
        """Reference number density of the initial lattice for re_density."""
        return kernels.lattice_constants(self.method.re_density, self.dim)[0]

    @property
    def surface_moment(self) -> float:
        """|sum_j w_ij r_ij| of a particle on a flat lattice surface (re_density), in m."""
        return kernels.surface_moment(self.method.re_density, self.dim) * self.l0

    @property
    def neighbor_count0(self) -> int:
        """N0: the neighbours of a particle of the initial lattice within re_density."""
        return kernels.lattice_neighbor_count(self.method.re_density, self.dim)

    @property
    def n0_laplacian(self) -> float:
        return kernels.lattice_constants(self.method.re_laplacian, self.dim)[0]

    @property
    def lambda0(self) -> float:
        """lambda0 for re_laplacian, in m^2."""
        return kernels.lattice_constants(self.method.re_laplacian, self.dim)[1] * self.l0**2

    @property
    def search_radius(self) -> float:
        """Neighbour search radius (max(re) + skin) l0, in metres."""
        return (max(self.method.re_density, self.method.re_laplacian) + self.search.skin) * self.l0

    @property
    def cell_size(self) -> float:
        return self.search_radius if self.method.neighbor_search == "cell" else self.l0

    @property
    def stencil(self) -> tuple[tuple[int, int], ...]:
        """((dy, half_width), ...): for each cell row offset dy the cells cx - half_width ..
        cx + half_width that a circle of radius search_radius around a point of cell
        (cx, cy) can reach (min cell-to-cell distance < search_radius)."""
        reach = self.search_radius / self.cell_size
        m = math.ceil(reach)
        rows = []
        for dy in range(-m, m + 1):
            gap_y = max(abs(dy) - 1, 0)
            if gap_y >= reach:
                continue
            half = 0
            while half + 1 <= m and (half + 1 - 1) ** 2 + gap_y**2 < reach**2:
                half += 1
            rows.append((dy, half))
        return tuple(rows)

    def capacities(self) -> dict[str, int]:
        """The capacities a run grows on overflow, as set (ppe_neighbors and near_neighbors
        only when set)."""
        out = {
            "row_capacity": self.capacity.row_capacity,
            "max_neighbors": self.capacity.max_neighbors,
        }
        for name in OPTIONAL_CAPACITIES:
            if getattr(self.capacity, name) is not None:
                out[name] = getattr(self.capacity, name)
        return out

    @property
    def near_columns(self) -> int:
        """Columns of the near table: near_neighbors, at most K (K: the table itself)."""
        return min(
            self.capacity.near_neighbors or self.capacity.max_neighbors, self.capacity.max_neighbors
        )

    @property
    def near_radius(self) -> float:
        """Radius of the near table, (re_density + skin) l0, in metres."""
        return (self.method.re_density + self.search.skin) * self.l0

    @property
    def ppe_columns(self) -> int:
        """Columns of a PPE row: ppe_neighbors, at most K."""
        return min(
            self.capacity.ppe_neighbors or self.capacity.max_neighbors, self.capacity.max_neighbors
        )

    def row_capacities(self) -> tuple[int, ...]:
        """Capacity of each stencil row (row_capacity for the longest row)."""
        widths = [2 * h + 1 for _, h in self.stencil]
        widest = max(widths)
        return tuple(
            self.capacity.row_capacity
            if w == widest
            else math.ceil(self.capacity.row_capacity * w / widest) + 1
            for w in widths
        )

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(cells in x, cells in y) covering the domain."""
        return tuple(
            max(1, math.ceil((h - l) / self.cell_size))
            for l, h in zip(self.domain_lo, self.domain_hi, strict=True)
        )

    @property
    def tolerance(self) -> float:
        if self.ppe.cg_tol is not None:
            return self.ppe.cg_tol
        return 1e-8 if self.dtype == "float64" else 1e-5

    def replace(self, **changes) -> Config:
        """A copy with `changes`, flat keys routed to their part (or whole parts by name)."""
        top, parts = _route(changes)
        for name, kw in parts.items():
            top[name] = dataclasses.replace(top.get(name, getattr(self, name)), **kw)
        return dataclasses.replace(self, **top)

    def setting(self, key: str):
        """The value of a setting or top-level field by its flat name."""
        return getattr(getattr(self, PART_OF[key]), key) if key in PART_OF else getattr(self, key)

    def to_dict(self) -> dict:
        """JSON-friendly fields (static arrays become lists)."""
        out = {}
        for key in FLAT_KEYS:
            v = self.setting(key)
            if isinstance(v, StaticArray):
                v = v.array.tolist()
            elif key == "probes":
                v = [dict(type=type(p).__name__, **dataclasses.asdict(p)) for p in v]
            out[key] = v
        return out
