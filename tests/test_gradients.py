"""Differentiable rollouts: gradients against finite differences, checkpointing, calibration."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.core.motion import Sway
from jaxmps.core.probes import PressureProbe


def _scene(method="sun"):
    return scenes.sloshing(
        length=0.4,
        depth=0.2,
        l0=0.02,
        motion=Sway(0.01, 6.0),
        method=method,
        probes=[PressureProbe("p", 0.0, 0.1)],
    )


def _loss(scene, n=30, checkpoint=None, truncate=None):
    def f(amplitude, gamma):
        m = Sway(amplitude, jnp.asarray(6.0), jnp.asarray(0.0), jnp.asarray(0.0))
        p = scene.params.replace(motion=m, gamma=gamma)
        _, d = jaxmps.rollout(scene, n, params=p, checkpoint=checkpoint, truncate=truncate)
        return jnp.mean((d.probes[:, 0] - 2000.0) ** 2) / 1e6

    return f


@pytest.mark.parametrize("method", ["classic", "sun"])
def test_gradient_matches_central_differences(method):
    s = _scene(method)
    f = _loss(s)
    a, g = jnp.asarray(0.01), s.params.gamma
    grad_a, grad_g = jax.grad(f, argnums=(0, 1))(a, g)
    for h in (1e-4, 1e-5):
        fd_a = (f(a + h, g) - f(a - h, g)) / (2 * h)
        assert float(grad_a) == pytest.approx(float(fd_a), rel=1e-3)
    fd_g = (f(a, g + 1e-5) - f(a, g - 1e-5)) / 2e-5
    assert float(grad_g) == pytest.approx(float(fd_g), rel=1e-3, abs=1e-6)


@functools.cache
def _value_and_grad(n=20, checkpoint=None, truncate=None):
    """(loss, d loss / d amplitude) of the sun sloshing loss, one compile per variant (the
    plain rollout is shared by the checkpoint and truncation tests)."""
    s = _scene()
    a, g = jnp.asarray(0.01), s.params.gamma
    value, grad = jax.value_and_grad(_loss(s, n, checkpoint, truncate))(a, g)
    return float(value), float(grad)


def test_checkpointed_rollout_equals_the_plain_one():
    plain, ckpt = _value_and_grad(), _value_and_grad(checkpoint=5)
    assert plain[0] == pytest.approx(ckpt[0], rel=1e-12)
    assert plain[1] == pytest.approx(ckpt[1], rel=1e-10)


def test_truncated_backpropagation_keeps_values_and_cuts_only_across_windows():
    plain, one_window = _value_and_grad(), _value_and_grad(truncate=20)
    windows = _value_and_grad(truncate=5)
    assert windows[0] == pytest.approx(plain[0], rel=1e-12)
    assert one_window[1] == pytest.approx(plain[1], rel=1e-10)
    assert np.isfinite(windows[1]) and windows[1] != pytest.approx(plain[1], rel=1e-6)


def test_twin_calibration_recovers_the_amplitude():
    s = _scene("classic")
    _, d = jaxmps.rollout(s, 60)
    t = np.asarray(d.time)
    target = {"p": (t[5::3], np.asarray(d.probes[5::3, 0]))}
    start = s.params.replace(motion=Sway(jnp.asarray(0.005), jnp.asarray(6.0), 0.0, 0.0))
    start = start.replace(motion=jaxmps.core.state.as_motion_arrays(start.motion, "float64"))
    r = jaxmps.calibrate(
        s,
        target,
        {"motion.amplitude": (0.0, 0.03)},
        params0=start,
        steps=10,
        optimizer=optax.adam(0.3),
        progress=False,
    )
    assert r.values["motion.amplitude"] == pytest.approx(0.01, rel=0.05)
    assert r.history[-1]["iteration"] == 10 and min(h["loss"] for h in r.history) < 1e-3


def test_multi_start_calibration_runs_its_starts_as_one_ensemble():
    s = _scene("classic")
    _, d = jaxmps.rollout(s, 60)
    t = np.asarray(d.time)
    target = {"p": (t[5::3], np.asarray(d.probes[5::3, 0]))}
    fit = {"motion.amplitude": (0.0, 0.03)}
    r = jaxmps.calibrate(
        s, target, fit, steps=8, optimizer=optax.adam(0.3), progress=False, starts=3
    )
    first = r.history[0]
    assert len(first["losses"]) == 3
    np.testing.assert_allclose(first["start_values"]["motion.amplitude"], [0.005, 0.015, 0.025])
    assert r.values["motion.amplitude"] == pytest.approx(0.01, rel=0.05)
    # a start's loss is that of a single-start fit from the same value
    p1 = s.params.replace(
        motion=s.params.motion.__class__(
            **{**s.params.motion.__dict__, "amplitude": jnp.asarray(0.025)}
        )
    )
    alone = jaxmps.calibrate(s, target, fit, params0=p1, steps=0, progress=False)
    assert first["losses"][2] == pytest.approx(alone.history[0]["loss"], rel=1e-9)
    with pytest.raises(ValueError, match="starts must be an int"):
        jaxmps.calibrate(s, target, fit, starts=0)


def test_calibration_refuses_unknown_probe_and_bad_bounds():
    s = _scene()
    with pytest.raises(ValueError, match="not a probe"):
        jaxmps.calibrate(s, {"nope": ([0.1], [1.0])}, {"gamma": (0.0, 1.0)})
    with pytest.raises(ValueError, match="hi > lo"):
        jaxmps.calibrate(s, {"p": ([0.01], [1.0])}, {"gamma": (1.0, 0.0)})


def test_vmap_over_two_parameter_sets_equals_two_runs():
    s = scenes.hydrostatic(width=0.1, depth=0.1, l0=0.02, settle=0)
    gammas = jnp.array([0.1, 0.3])

    def final_pressure(gamma):
        state, _ = jaxmps.rollout(s, 8, params=s.params.replace(gamma=gamma))
        return state.pressure

    batched = jax.vmap(final_pressure)(gammas)
    for k in range(2):
        np.testing.assert_allclose(batched[k], final_pressure(gammas[k]), rtol=1e-9, atol=1e-6)


def test_overflow_inside_a_differentiated_run_stops_the_calibration():
    s = _scene()
    small = scenes.Scene(
        s.name, s.config.replace(max_neighbors=6), s.params, s.state, s.kinds, s.meta
    )
    with pytest.raises(jaxmps.CalibrationError, match="capacit"):
        jaxmps.calibrate(
            small,
            {"p": ([0.005, 0.01], [2000.0, 2100.0])},
            {"gamma": (0.0, 1.0)},
            steps=1,
            progress=False,
        )


def test_jax_cg_solver_gives_the_pressure_and_gradient_of_the_projects_pcg():
    """solver="jax" (jax.scipy.sparse.linalg.cg) and the default "pcg" solve the same SPD
    system with the same multigrid preconditioner: solved tightly (1e-12), the probe history
    and the gradient of a rollout loss agree, and "jax" reports its residual but no
    iteration count. (At the default 1e-8 the two gradients of this 20-step loss differ by
    0.3 %: the rollout amplifies the adjoint solves' residuals.)"""
    base = _scene("sun")
    runs = {}
    for solver in ("pcg", "jax"):
        config = base.config.replace(solver=solver, preconditioner="multigrid", cg_tol=1e-12)
        s = dataclasses.replace(base, config=config)
        _, diag = jaxmps.rollout(s, 10)
        grad = jax.grad(_loss(s, n=10), argnums=(0, 1))(jnp.asarray(0.01), jnp.asarray(0.1))
        runs[solver] = (np.asarray(diag.probes), np.asarray(grad), diag)
    (p_pcg, g_pcg, d_pcg), (p_jax, g_jax, d_jax) = runs["pcg"], runs["jax"]
    assert np.all(np.asarray(d_pcg.cg_iterations) > 0)
    assert np.all(np.asarray(d_jax.cg_iterations) == -1)
    assert float(np.max(d_jax.cg_residual)) <= 1e-11
    np.testing.assert_allclose(p_jax, p_pcg, rtol=1e-9, atol=1e-9 * np.abs(p_pcg).max())
    np.testing.assert_allclose(g_jax, g_pcg, rtol=1e-6)
