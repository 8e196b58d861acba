"""Tank motions, their fictitious forces, and the pressure / level probes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.core.motion import Heave, Pitch, Sampled, Sway
from jaxmps.core.probes import LevelProbe, PressureProbe

G = jnp.array([0.0, -9.81])


def test_sway_force_is_minus_its_own_second_derivative():
    m = Sway(0.03, 4.0, 0.3, 0.5)
    for t in (0.1, 0.4, 0.9):
        x_dd = jax.grad(jax.grad(m.displacement))(t)
        f = m.body_force(G, t, None, None)
        np.testing.assert_allclose(f, G - jnp.array([x_dd, 0.0]), rtol=1e-12)
    # after the ramp: the analytic -A w^2 sin(w t + phase)
    t = 0.9
    analytic = -0.03 * 16 * np.sin(4 * t + 0.3)
    np.testing.assert_allclose(m.acceleration(t)[0], analytic, rtol=1e-12)


def test_heave_acts_vertically():
    f = Heave(0.02, 3.0).body_force(G, 0.7, None, None)
    assert f[0] == 0 and f[1] == pytest.approx(-9.81 + 0.02 * 9 * np.sin(2.1), rel=1e-12)


def test_pitch_forces_match_rotating_frame_formula():
    p = Pitch(0.1, 2.0, 0.0, (0.5, 0.3))
    x = jnp.array([[0.9, 0.1]])
    u = jnp.array([[0.2, -0.4]])
    t = 0.37
    th, w, dw = 0.1 * np.sin(0.74), 0.2 * np.cos(0.74), -0.4 * np.sin(0.74)
    r = np.array([0.4, -0.2])
    g = np.array([-9.81 * np.sin(th), -9.81 * np.cos(th)])
    expected = g - dw * np.array([-r[1], r[0]]) - 2 * w * np.array([0.4, 0.2]) + w**2 * r
    np.testing.assert_allclose(p.body_force(G, t, x, u)[0], expected, rtol=1e-12)


def test_zero_pitch_equals_the_static_tank_exactly():
    s = scenes.hydrostatic(width=0.1, depth=0.1, l0=0.02, settle=0)
    moving = s.params.replace(motion=jaxmps.core.state.as_motion_arrays(Pitch(0.0, 2.0), "float64"))
    a, _ = jaxmps.rollout(s, 15)
    b, _ = jaxmps.rollout(s, 15, params=moving)
    np.testing.assert_array_equal(a.position, b.position)


def test_sampled_motion_interpolates_and_is_differentiable():
    t = np.linspace(0, 2, 41)
    m = Sampled(t, 0.02 * np.sin(3 * t))
    assert float(m.value(0.73)) == pytest.approx(0.02 * np.sin(2.19), abs=2e-5)
    g = jax.grad(lambda v: Sampled(t, v, kind="sway").value(0.73))(
        jnp.asarray(0.02 * np.sin(3 * t))
    )
    assert np.all(np.isfinite(g)) and float(jnp.sum(g)) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def probed_tank():
    probes = [PressureProbe("deep", 0.1, 0.05), LevelProbe("level", 0.1), LevelProbe("wall", 0.0)]
    s = scenes.hydrostatic(width=0.2, depth=0.2, l0=0.01, probes=probes, method="classic", settle=0)
    return s, jaxmps.simulate(s, 0.3, progress=False)


def test_pressure_probe_at_depth_reads_rho_g_d(probed_tank):
    s, r = probed_tank
    late = r.probes["deep"]["time"] >= 0.15
    # the p = 0 surface sits l0/2 below the water line: the depth felt is d - l0/2
    expected = 1000 * 9.81 * (0.2 - 0.05 - 0.005)
    assert r.probes["deep"]["value"][late].mean() == pytest.approx(expected, rel=0.02)


def test_level_probe_reads_the_depth_within_l0(probed_tank):
    _, r = probed_tank
    for name in ("level", "wall"):
        assert np.abs(r.probes[name]["value"] - 0.2).max() < 0.01


def test_probe_history_is_written_to_hdf5(tmp_path):
    s = scenes.hydrostatic(width=0.1, depth=0.1, l0=0.02, probes=[LevelProbe("h", 0.05)], settle=0)
    jaxmps.simulate(s, 0.02, progress=False, save_every=4, out=tmp_path)
    back = jaxmps.driver.io.load(tmp_path / "result.h5")
    assert len(back.probes["h"]["time"]) == len(back.diagnostics["time"])
    assert back.probes["h"]["value"][0] == pytest.approx(0.1, abs=0.02)


def test_dry_pressure_probe_reads_zero():
    s = scenes.hydrostatic(
        width=0.2, depth=0.1, l0=0.02, probes=[PressureProbe("air", 0.1, 0.15)], settle=0
    )
    _, d = jaxmps.rollout(s, 3)
    assert np.all(np.asarray(d.probes) == 0)


@pytest.mark.parametrize(
    "probe, message",
    [(PressureProbe("out", 0.5, 0.1), "outside the tank"), (LevelProbe("neg", -0.1), "outside")],
)
def test_probe_outside_the_tank_is_refused(probe, message):
    with pytest.raises(ValueError, match=message):
        scenes.hydrostatic(width=0.2, depth=0.1, l0=0.02, probes=[probe], settle=0)


def test_sloshing_surface_moves_the_right_way():
    # a sway to +x accelerates the tank to the right: in the tank frame the water is pushed
    # left (f = -X'' < 0 while X'' > 0), so the level rises at the left wall first
    m = Sway(-0.01, 6.0)  # X = -A sin(w t): X'' = A w^2 sin(w t) > 0 at the start
    probes = [LevelProbe("left", 0.0), LevelProbe("right", 0.4)]
    s = scenes.sloshing(length=0.4, depth=0.2, l0=0.02, motion=m, probes=probes)
    r = jaxmps.simulate(s, 0.25, progress=False)
    left, right = r.probes["left"]["value"], r.probes["right"]["value"]
    assert left[-1] - right[-1] > 0.005


def test_initial_wave_starts_the_first_mode():
    probes = [LevelProbe("left", 0.0), LevelProbe("right", 0.4)]
    s = scenes.sloshing(length=0.4, depth=0.2, l0=0.02, initial_wave=0.01, probes=probes)
    t_quarter = 0.25 * 2 * np.pi / s.meta["omega1"]
    r = jaxmps.simulate(s, t_quarter, progress=False)
    rise = r.probes["left"]["value"][-1] - r.probes["right"]["value"][-1]
    assert 0.5 * 0.02 < rise < 1.5 * 0.02  # eta(0) - eta(L) = 2 A at a quarter period
