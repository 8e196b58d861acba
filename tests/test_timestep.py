"""The adaptive time step: its rule (`timestep.next_dt`), frames at the requested times, the
Courant limit held, and gradients of a run whose step sequence does not switch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.core import timestep


@pytest.fixture(scope="module")
def dam_break():
    s = scenes.dam_break(l0=0.146 / 10)
    return s, jaxmps.simulate(s, 0.4, save_interval=0.013, progress=False)


def _rule(u, a, dt, **limits):
    s = scenes.dam_break(l0=0.146 / 10, **limits)
    c, p = s.config, s.params
    f = lambda *v: float(timestep.next_dt(c, p, *map(jnp.asarray, v)))  # noqa: E731
    return f(dt, u, a), float(p.dt_ref), c


def test_next_dt_follows_the_courant_force_and_growth_limits():
    # fast flow: the Courant number of u (+ a dt) sets it, rounded down to the ladder
    dt, ref, c = _rule(u=10.0, a=0.0, dt=1.0)
    courant = c.limits.courant_limit * c.l0 / 10.0
    assert courant / 2**0.25 < dt <= courant
    k = np.log2(dt / ref) * timestep.RUNGS_PER_OCTAVE
    assert k == pytest.approx(round(k), abs=1e-9)
    # strong acceleration at rest: the force limit C_f sqrt(l0 / a)
    dt, _, c = _rule(u=0.0, a=1e4, dt=1.0, max_dt_ratio=100.0)
    force = c.limits.force_limit * np.sqrt(c.l0 / 1e4)
    assert force / 2**0.25 < dt <= force
    # calm flow: one rung of growth per step, never past max_dt_ratio dt_ref
    grown, ref, _ = _rule(u=1e-6, a=1e-6, dt=float(ref), max_dt_ratio=8.0)
    assert grown == pytest.approx(ref * 2**0.25)
    capped, ref, _ = _rule(u=1e-6, a=1e-6, dt=float(ref))
    assert capped == pytest.approx(ref)


def test_frames_land_on_the_requested_times(dam_break):
    _, r = dam_break
    k = np.arange(len(r.times))
    assert len(r.times) == 32  # ceil(0.4 / 0.013) intervals
    np.testing.assert_array_equal(r.times, k * 0.013)
    np.testing.assert_allclose(np.diff(r.diagnostics["time"]), r.diagnostics["dt"][1:], rtol=1e-9)


def test_adaptive_steps_hold_the_courant_limit_and_shrink_for_the_fast_front(dam_break):
    s, r = dam_break
    d = r.diagnostics
    assert d["courant"].max() <= s.config.limits.courant_limit
    # the front outruns the scene's reference speed 2 sqrt(g H): shorter steps than dt_ref
    assert d["dt"].min() < 0.8 * float(s.params.dt_ref)
    assert d["dt"].max() <= float(s.params.dt_ref) * (1 + 1e-12)


def test_gradient_of_a_run_whose_steps_do_not_switch_matches_central_differences():
    """A dam break whose steps grow one rung per step from dt_ref (the growth bound binds,
    not the flow), so a small change of gravity leaves the step sequence as it is."""
    s = scenes.dam_break(l0=0.146 / 8, adaptive_dt=True, max_dt_ratio=4.0)

    def f(g):
        _, d = jaxmps.rollout(s, 8, params=s.params.replace(gravity=jnp.stack([0.0, g])))
        return jnp.sum(d.u_max), d.dt

    g = s.params.gravity[1]
    dts = f(g)[1]
    np.testing.assert_allclose(dts / dts[0], 2.0 ** (np.arange(8) / 4), rtol=1e-9)
    grad = jax.grad(lambda v: f(v)[0])(g)
    h = 1e-5
    assert np.array_equal(f(g + h)[1], dts) and np.array_equal(f(g - h)[1], dts)
    fd = (f(g + h)[0] - f(g - h)[0]) / (2 * h)
    assert float(grad) == pytest.approx(float(fd), rel=1e-4)
