"""A plain NumPy/SciPy classic MPS step (Koshizuka & Oka 1996), the benchmark's reference.

    python -m experiments.benchmarks.bench_reference [--n 22] [--steps 5]

Written from the equations, independent of jaxmps (only the scene's initial particles, kinds,
dt and physical constants are taken from `jaxmps.scenes.dam_break`). With r_ij = r_j - r_i,
w(r) = re/r - 1 (r < re), d = 2:

    n0, lambda0   from the initial square lattice (re = 2.1 l0 and 3.1 l0)
    <lap f>_i   = 2d/(lambda0 n0) sum_j (f_j - f_i) w_ij                 re = 3.1 l0
    <grad p>_i  = d/n0 sum_j (p_j - p^_i) r_ij/|r_ij|^2 w_ij, p^_i = min over the support
    1. u* = u^n + dt (nu <lap u>^n + g),  x* = x^n + dt u*               (fluid only)
    2. n*_i = sum_j w_ij (re = 2.1 l0, all particles) for fluid and wall particles
    3. free surface: n*_i < beta n0 (beta = 0.97), p = 0 there
    4. PPE on the other fluid/wall particles (dummy walls carry no unknown):
           c sum_{j active} w_ij (p_i - p_j) + kappa rho/dt^2 p_i = gamma rho/dt^2 (n*_i - n0)/n0
       c = 2d/(lambda0 n0), gamma = 0.2, kappa = 0.45e-9 1/Pa; assembled as a scipy.sparse
       CSR matrix, solved by scipy.sparse.linalg.cg (Jacobi preconditioner, rtol 1e-8, warm
       start from the previous pressure); p clipped at 0
    5. u' = -dt/rho <grad p>  over fluid and wall neighbours, u^{n+1} = u* + u',
       x^{n+1} = x* + dt u'
Neighbours: scipy.spatial.cKDTree.query_pairs at x^n (3.1 l0, for the viscosity) and at x*
(3.1 l0, which contains the 2.1 l0 pairs). No collision safeguard (jaxmps classic has one;
it does not fire in a tank at rest, which is what the check below uses).

The check: 10 steps from the scene's state at rest, against `jaxmps.driver.rollout.run_steps`
(classic, collision off) on the same particles: the relative L2 difference of the pressures,
and the bottom fluid row's mean pressure over rho g H (the pressure builds up from the first
steps, p = 0 after the first one, so it is still a fraction of rho g H, the same in both
codes). Timing: median per step over `--steps` steps, neighbour search included.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg
from scipy.spatial import cKDTree

DIM = 2


def weight(r: np.ndarray, re: float) -> np.ndarray:
    return np.where((r > 0) & (r < re), re / np.where(r > 0, r, 1.0) - 1.0, 0.0)


def lattice_constants(l0: float, re: float) -> tuple[float, float]:
    """n0 and lambda0 of a particle in a full square lattice of spacing l0."""
    k = int(np.ceil(re / l0)) + 1
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    r = l0 * np.hypot(i, j).ravel()
    w = weight(r, re)
    return float(w.sum()), float((r**2 * w).sum() / w.sum())


class ClassicMPS:
    """State and constants of the reference; `step()` advances by dt."""

    def __init__(self, position, kinds, l0, dt, *, rho=1000.0, nu=1e-6, g=(0.0, -9.81),
                 gamma=0.2, beta=0.97, kappa=0.45e-9, tol=1e-8, pressure=None):  # fmt: skip
        self.x = np.array(position, dtype=np.float64)
        kinds = np.asarray(kinds)
        self.nf = int(np.sum(kinds == 0))
        self.na = int(np.sum(kinds <= 1))
        assert np.all(kinds[: self.nf] == 0) and np.all(kinds[self.nf : self.na] == 1)
        self.u = np.zeros_like(self.x)
        self.p = np.zeros(self.na) if pressure is None else np.array(pressure[: self.na], float)
        self.l0, self.dt, self.rho, self.nu = l0, dt, rho, nu
        self.g = np.asarray(g, float)
        self.gamma, self.beta, self.kappa, self.tol = gamma, beta, kappa, tol
        self.re_n, self.re_l = 2.1 * l0, 3.1 * l0
        self.n0, _ = lattice_constants(l0, self.re_n)
        self.n0_l, self.lambda0 = lattice_constants(l0, self.re_l)
        self.c_lap = 2 * DIM / (self.lambda0 * self.n0_l)
        self.cg_iterations = 0

    def _pairs(self, x: np.ndarray):
        """Directed pairs (i, j), i != j, |r_ij| < 3.1 l0, sorted by i; r_ij and |r_ij|."""
        ij = cKDTree(x).query_pairs(self.re_l, output_type="ndarray")
        i = np.concatenate([ij[:, 0], ij[:, 1]])
        j = np.concatenate([ij[:, 1], ij[:, 0]])
        order = np.argsort(i, kind="stable")
        i, j = i[order], j[order]
        r = x[j] - x[i]
        return i, j, r, np.sqrt(np.sum(r * r, axis=1))

    def step(self) -> None:
        nf, na, n, dt = self.nf, self.na, len(self.x), self.dt
        # 1. explicit viscosity + gravity at x^n
        i, j, _, dist = self._pairs(self.x)
        wl = weight(dist, self.re_l)
        W = sp.csr_matrix((wl, (i, j)), shape=(n, n))
        lap = self.c_lap * (W @ self.u - np.asarray(W.sum(axis=1)) * self.u)
        u = self.u.copy()
        u[:nf] += dt * (self.nu * lap[:nf] + self.g)
        x = self.x.copy()
        x[:nf] += dt * u[:nf]
        # 2.-3. number density at x*, free surface
        i, j, r, dist = self._pairs(x)
        wn = weight(dist, self.re_n)
        wl = weight(dist, self.re_l)
        n_star = np.bincount(i, weights=wn, minlength=n)[:na]
        surface = n_star < self.beta * self.n0
        # 4. PPE over the non-surface active particles
        act = (i < na) & (j < na)
        Wa = sp.csr_matrix((self.c_lap * wl[act], (i[act], j[act])), shape=(na, na))
        diag = np.asarray(Wa.sum(axis=1)).ravel() + self.kappa * self.rho / dt**2
        inner = np.flatnonzero(~surface)
        A = (sp.diags(diag[inner]) - Wa[inner][:, inner]).tocsr()
        b = self.gamma * self.rho / dt**2 * (n_star[inner] - self.n0) / self.n0
        inv = 1.0 / diag[inner]
        M = LinearOperator(A.shape, matvec=lambda v: inv * v, dtype=float)
        count = [0]

        def cb(_):
            count[0] += 1

        p_in, info = cg(A, b, x0=self.p[inner], rtol=self.tol, atol=0.0, M=M, maxiter=5000,
                        callback=cb)  # fmt: skip
        assert info == 0, f"CG did not converge (info {info})"
        self.cg_iterations = count[0]
        p = np.zeros(na)
        p[inner] = np.maximum(p_in, 0.0)
        # 5. pressure gradient (minimum-pressure form) over active neighbours within 2.1 l0
        use = (wn > 0) & (j < na) & (i < nf)
        iu, ju, ru, du, wu = i[use], j[use], r[use], dist[use], wn[use]
        pj = p[ju]
        starts = np.searchsorted(iu, np.arange(nf))
        has = np.diff(np.append(starts, len(iu))) > 0
        pmin = p[:nf].copy()
        if len(iu):
            red = np.minimum.reduceat(pj, np.minimum(starts, len(iu) - 1))
            pmin[has] = np.minimum(pmin[has], red[has])
        coef = (pj - pmin[iu]) / du**2 * wu
        grad = np.zeros((nf, 2))
        for k in range(2):
            grad[:, k] = np.bincount(iu, weights=coef * ru[:, k], minlength=nf)
        grad *= DIM / self.n0
        du_ = -dt / self.rho * grad
        u[:nf] += du_
        x[:nf] += dt * du_
        self.x, self.u, self.p = x, u, p


def check(n: int, steps: int, compare: int = 10) -> dict:
    """`compare` steps from rest against jaxmps (classic, no collision) on the same particles,
    then the timing of `steps` more steps of the reference."""
    import jax

    from jaxmps import scenes
    from jaxmps.driver.rollout import run_steps

    scene = scenes.dam_break(l0=0.146 / n, method="classic", collision=False)
    c = scene.config
    ref = ClassicMPS(np.asarray(scene.state.position), np.asarray(scene.kinds), c.l0,
                     float(scene.params.dt), pressure=np.asarray(scene.state.pressure))  # fmt: skip
    assert abs(ref.n0 - c.n0) < 1e-9 * c.n0, (ref.n0, c.n0)
    iters = []
    for _ in range(compare):
        ref.step()
        iters.append(ref.cg_iterations)
    new, diag = jax.block_until_ready(run_steps(c, scene.params, scene.state, compare))
    p_jax = np.asarray(new.pressure)[: c.n_active]
    err = np.linalg.norm(ref.p - p_jax) / np.linalg.norm(p_jax)
    x0 = np.asarray(scene.state.position)[: c.n_fluid]
    bottom = x0[:, 1] < x0[:, 1].min() + 0.5 * c.l0
    rho_g_h = 1000.0 * 9.81 * 2 * 0.146
    bottom_ref = ref.p[: c.n_fluid][bottom].mean() / rho_g_h
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        ref.step()
        times.append(time.perf_counter() - t0)
        iters.append(ref.cg_iterations)
    ms = 1e3 * statistics.median(times)
    return dict(
        fluid=c.n_fluid,
        particles=c.n_total,
        compare_steps=compare,
        p_rel_diff_vs_jaxmps=float(err),
        bottom_p_ref_rhogH=float(bottom_ref),
        bottom_p_jaxmps_rhogH=float(p_jax[: c.n_fluid][bottom].mean() / rho_g_h),
        cg_iter_ref=float(np.mean(iters)),
        cg_iter_jaxmps=float(np.mean(np.asarray(diag.cg_iterations))),
        ms_per_step=ms,
        particle_steps_per_s=c.n_fluid / (ms * 1e-3),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=22, help="l0 = 0.146 m / n (fluid 2 n^2)")
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    print(check(args.n, args.steps))


if __name__ == "__main__":
    main()
