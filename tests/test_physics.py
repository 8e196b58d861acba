"""Short runs whose outcome is known: water at rest and a collapsing column."""

import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.post import validation


@pytest.fixture(scope="module")
def dam_break_f64():
    s = scenes.dam_break(l0=0.146 / 10)
    return jaxmps.simulate(s, 0.17, progress=False)  # T = t sqrt(2g/a) ~ 2


@pytest.fixture(scope="module")
def at_rest():
    out = {}
    for method in ("classic", "sun"):
        # from the lattice: sun's growing lattice mode reaches 0.26 sqrt(g h) in 0.5 s from
        # it and 0.34 from the settled start (docs/decisions.md, "The growing mode ...")
        s = scenes.hydrostatic(width=0.2, depth=0.2, l0=0.01, method=method, settle=0)
        r = jaxmps.simulate(s, 0.5, progress=False)
        out[method] = (r, validation.hydrostatic_errors(r))
    return out


@pytest.mark.parametrize("method", ["classic", "sun"])
def test_tank_at_rest_stays_hydrostatic(at_rest, method):
    r, e = at_rest[method]
    # at 20 particles per depth the p = 0 surface sits l0/2 below the water line, a first-order
    # bias of -l0/(2h - l0) = -2.6 % at the bottom row; beyond that the mean must be hydrostatic
    assert abs(e["bottom_pressure_error"]) < 0.04
    assert e["interior_noise"] < 0.1
    assert e["escaped"] == 0
    assert e["max_speed"] < 0.3
    assert r.summary["mean_cg_iterations"] > 1


def test_sun_preset_is_quieter_than_classic_at_rest(at_rest):
    assert at_rest["sun"][1]["interior_noise"] < 0.8 * at_rest["classic"][1]["interior_noise"]


def test_dam_break_front_moves_forward_and_matches_martin_moyce(dam_break_f64):
    e = validation.dam_break_errors(dam_break_f64)
    Z = np.asarray(e["Z"])
    assert Z[0] == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.diff(Z) >= -1e-3) and Z[-1] > 2.0
    assert e["rms_shifted"] < 0.15  # the floor at a/20; met already at a/10
    assert 0 < e["shift"] <= 0.3  # the simulated front leads the experiment's time origin
    assert np.all(np.isfinite(dam_break_f64.pressures))


def test_float32_dam_break_agrees_with_float64(dam_break_f64):
    s = scenes.dam_break(l0=0.146 / 10, dtype="float32")
    assert s.state.position.dtype == np.float32
    r = jaxmps.simulate(s, 0.17, progress=False)
    assert r.positions.dtype == np.float32
    z32 = np.asarray(validation.dam_break_errors(r)["Z"])
    z64 = np.asarray(validation.dam_break_errors(dam_break_f64)["Z"])
    assert np.abs(z32 - z64).max() < 0.02


def test_standing_wave_frequency_has_the_linear_and_the_deep_water_limits():
    from jaxmps.scenes.sloshing import natural_frequency, standing_wave_frequency

    assert standing_wave_frequency(1.0, 0.3, 0.0) == natural_frequency(1.0, 0.3)
    k, a = np.pi, 0.02  # deep water: Rayleigh's omega0 (1 - (kA)^2 / 8)
    deep = standing_wave_frequency(1.0, 5.0, a) / natural_frequency(1.0, 5.0)
    assert deep == pytest.approx(1 - (k * a) ** 2 / 8, rel=1e-9)
    # at h/L = 0.2 the correction has the other sign: the wave is faster (9/T^4 dominates)
    assert standing_wave_frequency(1.0, 0.2, a) > natural_frequency(1.0, 0.2)
