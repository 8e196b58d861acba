"""How many CG iterations other multigrid coarse spaces would need: bounds, not timings.

    python -m experiments.benchmarks.coarse_space [--size 5k] [--method classic] [--steps 20]
        [--tag NAME]

Runs the dam break (`bench.make_scene`, multigrid) for `--steps` steps, captures the PPE the
next step hands to `pressure.solve` (`bench.capture_system`, with the positions it was
assembled at) and solves it by PCG in NumPy/SciPy from the step's warm start to the step's
tolerance, ||r|| <= tol ||b||, with each preconditioner M below. A is the captured matrix
(diagonal D, couplings -w_ij); omega = Config.mg_omega; P is a prolongation onto a coarse space
of free (non-Dirichlet) unknowns, A_c = P^T A P its Galerkin operator, solved exactly (sparse
LU) where a row says "exact": that bounds what any hierarchy below the first coarse level could
reach.

- `vcycle`: the shipped preconditioner, `multigrid.precondition` (jaxmps, the step's own).
- `jacobi`: M = D^-1.
- `two-level constant, h`: P_iI = 1 for the cell I of h l0 holding particle i (the shipped
  aggregation at h = Config.mg_cell); the symmetric two-grid cycle
      x1 = omega D^-1 r, e = alpha A_c^-1 P^T (r - A x1), x2 = x1 + P e,
      z = x2 + omega D^-1 (r - A x2).
- `two-level linear, h`: the same cycle with bilinear P on the nodes of an h l0 grid.
- `hybrid, h`: M = D^-1 + (I - omega D^-1 A) P alpha A_c^-1 P^T (I - omega A D^-1), which is
  SPD and needs no fine matvec (A P is stored): one matvec fewer per CG iteration.
- `hybrid, shipped grid cycle`: the hybrid with the shipped grid V-cycle as A_c^-1.
- `fine sweeps nu`: nu Jacobi sweeps before and after the shipped grid cycle (2 nu matvecs).

`coarse_unknowns`: the non-empty cells (or nodes) of the first coarse level. `fine_matvecs`
counts the matvecs with A per CG iteration, CG's own included, as the shipped code would do
them (the residual after a coarse correction from the stored rows of A P, as
`multigrid.precondition` does): the cost that an iteration count must be weighed against.
Writes results/coarse_space_<size>_<method>[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import functools

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from experiments.benchmarks import write_table
from experiments.benchmarks.common import capture_system, make_scene
from jaxmps.core import multigrid, pressure
from jaxmps.driver.rollout import run_steps


def pcg(a, b, x0, precondition, tol: float, maxiter: int = 2000) -> int:
    """Iterations of PCG from x0 until ||b - A x|| <= tol ||b||."""
    x = x0.copy()
    r = b - a @ x
    z = precondition(r)
    d, rz, b_norm = z.copy(), r @ z, np.linalg.norm(b)
    for k in range(maxiter):
        if np.linalg.norm(r) <= tol * b_norm:
            return k
        ad = a @ d
        step = rz / (d @ ad)
        x += step * d
        r -= step * ad
        z = precondition(r)
        rz, rz_old = r @ z, rz
        d = z + rz / rz_old * d
    return maxiter


def constant_prolongation(position, free, lo, hi, h):
    """P_iI = 1 for the free particle i in the square cell I of side h (row-major cells)."""
    m = np.maximum(1, np.ceil((hi - lo) / h).astype(int))
    c = np.clip(np.floor((position - lo) / h).astype(int), 0, m - 1)
    n = position.shape[0]
    return sp.csr_matrix((free.astype(float), (np.arange(n), c[:, 1] * m[0] + c[:, 0])))


def linear_prolongation(position, free, lo, hi, h):
    """Bilinear P on the nodes lo + (I, J) h of a grid covering the domain."""
    m = np.ceil((hi - lo) / h).astype(int) + 1
    s = (position - lo) / h
    i0 = np.clip(np.floor(s).astype(int), 0, m - 2)
    t = np.clip(s - i0, 0.0, 1.0)
    n = position.shape[0]
    rows, cols, vals = [], [], []
    for dy in (0, 1):
        for dx in (0, 1):
            wx = t[:, 0] if dx else 1.0 - t[:, 0]
            wy = t[:, 1] if dy else 1.0 - t[:, 1]
            rows.append(np.arange(n))
            cols.append((i0[:, 1] + dy) * m[0] + i0[:, 0] + dx)
            vals.append(wx * wy * free)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))))


def coarse(a, p):
    """(P restricted to its non-empty columns, sparse LU solve of P^T A P on them)."""
    p = p.tocsc()[:, np.flatnonzero(np.asarray(abs(p).sum(axis=0)).ravel() > 0)].tocsr()
    return p, spl.factorized((p.T @ a @ p).tocsc())


def two_level(a, diag, p, alpha, omega):
    p, solve = coarse(a, p)

    def m(r):
        x = omega * r / diag
        x = x + p @ (alpha * solve(p.T @ (r - a @ x)))
        return x + omega * (r - a @ x) / diag

    return m, p.shape[1]


def hybrid(a, diag, p, alpha, omega):
    p, solve = coarse(a, p)
    ap = (a @ p).tocsr()

    def m(r):
        e = alpha * solve(p.T @ r - ap.T @ (omega * r / diag))
        return r / diag + p @ e - omega * (ap @ e) / diag

    return m, p.shape[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", default="5k")
    ap.add_argument("--method", default="classic")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()

    s = make_scene(args.size, args.method, preconditioner="multigrid")
    config = s.config
    state, _ = run_steps(config, s.params, s.state, args.steps)
    system, x0, position = capture_system(config, s.params, state, with_position=True)
    index, weight = np.asarray(system.index), np.asarray(system.weight)
    diag, b = np.asarray(system.diagonal), np.asarray(system.rhs)
    dirichlet, position = np.asarray(system.dirichlet), np.asarray(position)
    free = ~dirichlet
    n = diag.size
    rows = np.broadcast_to(np.arange(n), index.shape).ravel()
    a = sp.csr_matrix((-weight.ravel(), (rows, index.ravel())), shape=(n, n)) + sp.diags(diag)
    x0 = np.where(dirichlet, 0.0, np.asarray(x0))
    tol, omega, l0 = config.tolerance, config.ppe.mg_omega, config.l0
    lo, hi = np.asarray(config.domain_lo), np.asarray(config.domain_hi)
    solve = functools.partial(pcg, a, b, x0, tol=tol)

    hierarchy = multigrid.build(config, system)
    matvec = functools.partial(pressure.apply, system)
    shipped = jax.jit(
        lambda r: multigrid.precondition(config, hierarchy, matvec, system.diagonal, r)
    )
    ny, nx = hierarchy.stencils[0].shape[2:]
    cell = np.asarray(hierarchy.cell)
    grid_cycle = jax.jit(lambda rc: multigrid._grid_vcycle(config, hierarchy, 0, rc))

    def fine_sweeps(nu):
        def m(r):
            x = np.zeros_like(r)
            for _ in range(nu):
                x = x + omega * (r - a @ x) / diag
            res = r - a @ x
            rc = np.bincount(cell, weights=res, minlength=ny * nx + 1)[:-1].reshape(ny, nx)
            e = config.ppe.mg_overcorrection * np.asarray(grid_cycle(jnp.asarray(rc)))
            x = x + np.concatenate([e.ravel(), [0.0]])[cell]
            for _ in range(nu):
                x = x + omega * (r - a @ x) / diag
            return x

        return m

    coupling, neighbor = np.asarray(hierarchy.coupling), np.asarray(hierarchy.neighbor_cell)
    grid = (ny + 2, nx + 2)  # the padded grid that neighbor_cell indexes

    def hybrid_grid(r):
        x1 = omega * r / diag
        rc = np.bincount(cell, weights=r, minlength=ny * nx + 1)[:-1].reshape(ny, nx)
        apt = np.bincount(neighbor.ravel(), (coupling * x1).ravel(), minlength=np.prod(grid))
        rc = rc - apt.reshape(grid)[1:-1, 1:-1]
        e = config.ppe.mg_overcorrection * np.asarray(grid_cycle(jnp.asarray(rc)))
        ape = (coupling * np.pad(e, 1).ravel()[neighbor]).sum(axis=0)
        return r / diag + np.concatenate([e.ravel(), [0.0]])[cell] - omega * ape / diag

    base = dict(size=args.size, method=args.method, n_unknowns=n, free=int(free.sum()))
    out = []

    def row(name, h, alpha, unknowns, matvecs, m):
        out.append(
            {
                "preconditioner": name,
                "h_l0": h,
                "alpha": alpha,
                "coarse_unknowns": unknowns,
                "fine_matvecs": matvecs,
                "cg_iterations": solve(m),
                **base,
            }
        )
        print(out[-1], flush=True)

    cells = np.unique(cell[cell < ny * nx]).size  # the non-empty cells of the first level
    row(
        "vcycle",
        config.ppe.mg_cell,
        config.ppe.mg_overcorrection,
        cells,
        2,
        lambda r: np.asarray(shipped(r)),
    )
    row("jacobi", "", "", 0, 1, lambda r: r / diag)
    row(
        "hybrid, shipped grid cycle",
        config.ppe.mg_cell,
        config.ppe.mg_overcorrection,
        cells,
        1,
        hybrid_grid,
    )
    for nu in (2, 3):
        row(
            f"fine sweeps {nu}",
            config.ppe.mg_cell,
            config.ppe.mg_overcorrection,
            cells,
            2 * nu,
            fine_sweeps(nu),
        )
    for h in (config.ppe.mg_cell, 4.0, 3.0):
        p_const = constant_prolongation(position, free, lo, hi, h * l0)
        p_lin = linear_prolongation(position, free, lo, hi, h * l0)
        for alpha in (1.0, 1.3, 1.6):
            m, k = two_level(a, diag, p_const, alpha, omega)
            row("two-level constant, exact", h, alpha, k, 2, m)
        m, k = two_level(a, diag, p_lin, 1.0, omega)
        row("two-level linear, exact", h, 1.0, k, 2, m)
        m, k = hybrid(a, diag, p_const, 1.3, omega)
        row("hybrid constant, exact", h, 1.3, k, 1, m)
    name = f"coarse_space_{args.size}_{args.method}" + (f"_{args.tag}" if args.tag else "")
    write_table(name, out)


if __name__ == "__main__":
    main()
