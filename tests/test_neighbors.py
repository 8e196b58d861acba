import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import brute_force, table_sets

from jaxmps import scenes
from jaxmps.core import flags, neighbors
from jaxmps.core.config import Config
from jaxmps.core.flags import Flag

build = jax.jit(neighbors.build, static_argnums=0)


def _config(n, n_active, **kw):
    base = dict(
        n_fluid=n_active,
        n_wall=0,
        n_dummy=n - n_active,
        l0=0.05,
        domain_lo=(0.0, 0.0),
        domain_hi=(2.0, 1.5),
        max_neighbors=80,
        row_capacity=120,
    )
    base.update(kw)
    return Config.create(**base)


def test_random_points_match_brute_force():
    rng = np.random.default_rng(0)
    x = rng.uniform([0, 0], [2.0, 1.5], size=(600, 2))
    c = _config(600, 450)
    table, stats = build(c, jnp.asarray(x))
    assert int(stats.flags) == 0
    assert table_sets(table) == brute_force(x, 450, c.search_radius)
    np.testing.assert_array_equal(
        table.count, [len(s) for s in brute_force(x, 450, c.search_radius)]
    )


def test_dam_break_lattice_matches_brute_force():
    s = scenes.dam_break(l0=0.146 / 8)
    c = s.config
    table, stats = build(c, s.state.position)
    assert int(stats.flags) == 0
    assert table_sets(table) == brute_force(s.state.position, c.n_active, c.search_radius)


def test_interior_lattice_count():
    # an interior fluid particle of the lattice has exactly the closed-form count
    s = scenes.hydrostatic(width=0.4, depth=0.4, l0=0.02, settle=0)
    c = s.config
    table, _ = build(c, s.state.position)
    from jaxmps.core.kernels import lattice_neighbor_count

    expected = lattice_neighbor_count(c.method.re_laplacian + c.search.skin)
    assert int(jnp.max(table.count)) == expected


@pytest.mark.parametrize("which", ["max_neighbors", "row_capacity"])
def test_overflow_is_flagged_not_silent(which):
    rng = np.random.default_rng(1)
    x = rng.uniform([0, 0], [2.0, 1.5], size=(600, 2))
    c = _config(600, 600, **{which: 5})
    _, stats = build(c, jnp.asarray(x))
    bit = Flag.NEIGHBOR_OVERFLOW if which == "max_neighbors" else Flag.CELL_OVERFLOW
    assert int(stats.flags) & bit
    true_max = max(len(s) for s in brute_force(x, 600, c.search_radius))
    if which == "max_neighbors":
        assert int(stats.max_count) == true_max  # the true count is reported for regrowth


def test_near_table_is_the_table_within_the_near_radius():
    """The near table holds exactly the neighbours within (re_density + skin) l0, in the
    table's order; too few columns set NEAR_OVERFLOW and report the true need."""
    rng = np.random.default_rng(3)
    x = rng.uniform([0, 0], [2.0, 1.5], size=(600, 2))
    c = _config(600, 450)
    expected = brute_force(x, 450, c.near_radius)
    need = max(len(s) for s in expected)
    assert need < c.capacity.max_neighbors
    table, stats = build(c.replace(near_neighbors=need), jnp.asarray(x))
    assert int(stats.flags) == 0 and int(stats.max_near) == need
    assert table.near_index.shape == (450, need)
    near_sets = table_sets(table._replace(index=table.near_index, mask=table.near_mask))
    assert near_sets == expected
    # the near columns keep the order of the table's columns
    index, mask = np.asarray(table.index), np.asarray(table.mask)
    near_index, near_mask = np.asarray(table.near_index), np.asarray(table.near_mask)
    for i in range(0, 450, 37):
        in_near = [j for j in index[i][mask[i]] if j in set(expected[i])]
        assert near_index[i][near_mask[i]].tolist() == in_near
    _, stats = build(c.replace(near_neighbors=need - 1), jnp.asarray(x))
    assert int(stats.flags) & Flag.NEAR_OVERFLOW
    assert int(stats.max_near) == need
    assert "near_neighbors" in " ".join(flags.describe(int(stats.flags)))
    with pytest.raises(ValueError, match="near_neighbors"):
        c.replace(near_neighbors=0)


def test_particle_outside_domain_is_flagged_and_index_stays_valid():
    rng = np.random.default_rng(2)
    x = rng.uniform([0, 0], [2.0, 1.5], size=(100, 2))
    x[3] = [5.0, -3.0]
    x[7] = [np.nan, 0.2]
    c = _config(100, 100)
    table, stats = build(c, jnp.asarray(x))
    assert int(stats.flags) & Flag.OUT_OF_DOMAIN
    assert int(jnp.max(table.index)) < 100 and int(jnp.min(table.index)) >= 0


def test_fine_and_traditional_cell_links_give_identical_neighbour_sets():
    rng = np.random.default_rng(3)
    s = scenes.dam_break(l0=0.146 / 8, neighbor_search="fine")
    x = np.asarray(s.state.position).copy()
    nf = s.config.n_fluid
    x[:nf] += rng.uniform(-0.2, 0.2, (nf, 2)) * s.config.l0
    fine = s.config.replace(row_capacity=2 * s.config.capacity.row_capacity)
    cell = scenes.dam_break(l0=0.146 / 8, neighbor_search="cell").config
    t_fine, s_fine = build(fine, jnp.asarray(x))
    t_cell, s_cell = build(
        cell.replace(row_capacity=2 * cell.capacity.row_capacity), jnp.asarray(x)
    )
    assert int(s_fine.flags) == 0 and int(s_cell.flags) == 0
    assert (
        table_sets(t_fine)
        == table_sets(t_cell)
        == brute_force(x, fine.n_active, fine.search_radius)
    )


def test_fine_stencil_covers_the_search_circle():
    c = scenes.dam_break(l0=0.146 / 8, neighbor_search="fine").config
    reach = c.search_radius / c.cell_size
    cells = sum(2 * h + 1 for _, h in c.stencil)
    assert cells < 9 * reach**2  # less area than the 3 x 3 block of cells of size r_s
    # every cell offset that a circle of radius r_s can touch is in the stencil
    rows = dict(c.stencil)
    for dy in range(-6, 7):
        for dx in range(-6, 7):
            gap = np.hypot(max(abs(dx) - 1, 0), max(abs(dy) - 1, 0))
            if gap < reach:
                assert dy in rows and abs(dx) <= rows[dy]


def test_rollout_reuses_the_table_and_matches_a_fresh_search_every_step(jit_step):
    """The carried (Verlet) table is searched again only when needed, and the trajectory equals
    stepping with a new search every step (up to the order of the sums)."""
    from jaxmps import scenes
    from jaxmps.driver.rollout import run_steps

    s = scenes.dam_break(l0=0.146 / 8, method="sun")
    c = s.config.replace(row_capacity=24)  # room for the collapse (the scene sizes it at rest)
    n = 60
    final, diag = run_steps(c, s.params, s.state, n)
    state = s.state
    for _ in range(n):
        state, _ = jit_step(c, s.params, state)
    searches = np.asarray(diag.rebuilt)
    assert searches[0] == 1 and 0 < searches.sum() < n  # reused, and rebuilt when needed
    assert int(np.bitwise_or.reduce(np.asarray(diag.flags))) == 0
    gap = np.abs(np.asarray(final.position) - np.asarray(state.position)).max()
    assert gap < 1e-9 * c.l0


@pytest.mark.parametrize("k, capacity", [(20, 8), (70, 40)])
def test_compact_columns_lists_the_true_columns_in_order(k, capacity):
    """One and several 32-bit words; rows empty, partly and over full (only the first kept)."""
    rng = np.random.default_rng(k)
    mask = rng.random((60, k)) < rng.random((60, 1))
    mask[0] = False
    mask[1] = True
    got = np.asarray(neighbors.compact_columns(jnp.asarray(mask), capacity))
    assert got.shape == (capacity, 60) and got.dtype == np.int32
    for i in range(60):
        want = np.nonzero(mask[i])[0][:capacity]
        np.testing.assert_array_equal(got[: len(want), i], want)
        assert np.all(got[len(want) :, i] == k)
