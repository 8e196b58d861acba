"""The enhanced preset: sun with the artificial viscosity, the gradient correction, the
extrapolated surface and its surface set. A tank at rest stays quiet where the sun preset's
pressure flips."""

import numpy as np
import pytest

import jaxmps
from jaxmps import presets, scenes
from jaxmps.post import validation


def test_enhanced_is_sun_with_its_corrections():
    e, s = presets.enhanced(), presets.sun()
    assert {k: v for k, v in e.items() if k in s} == s
    assert e["artificial_viscosity"] and not e["av_walls"] and e["av_alpha"] > 0
    assert e["gradient_correction"] and e["free_surface"] == "extrapolated"
    assert 0 < e["surface_asymmetry"] < 1 and 0 < e["surface_blend"] < 1


def test_a_scene_or_case_that_names_no_preset_runs_enhanced():
    from jaxmps.app import casefile

    for build, l0 in (
        (scenes.hydrostatic, 0.05),
        (scenes.dam_break, 0.146 / 4),
        (scenes.sloshing, 0.05),
    ):
        assert build(l0=l0).config == build(l0=l0, method="enhanced").config
        assert build(l0=l0).config != build(l0=l0, method="sun").config
    case = casefile.loads_case('scene = "hydrostatic"\nl0 = 0.05\n')
    assert case.method == "enhanced"
    assert casefile.case_from_overrides("hydrostatic", {}, l0=0.05).method == "enhanced"


@pytest.fixture(scope="module")
def rest():
    """The 0.4 m x 0.2 m tank at h/20 for 1.5 s with frames every 5 steps, both presets."""
    out = {}
    for method in ("sun", "enhanced"):
        tank = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.01, method=method)
        r = jaxmps.simulate(tank, 1.5, save_every=5, progress=False)
        out[method] = validation.hydrostatic_errors(r)
    return out


def test_a_tank_at_rest_with_enhanced_is_quieter_than_with_sun(rest):
    sun, enhanced = rest["sun"], rest["enhanced"]
    # measured: worst frame 0.016 against 0.18 rho g h (sun's field flips), noise 0.014
    # against 0.057, bottom +0.02 %, the fastest particle in the second half 0.030 against
    # 0.46 sqrt(g h) (0.029-0.036 with the solves stopped at cg_tol 1e-6 to 1e-9); without
    # the surface set (surface_asymmetry = surface_blend = 0) 0.085, a burst of a surface
    # particle by a side wall at t = 1.31 s
    assert enhanced["worst_frame_noise"] < 0.05  # no flip of the whole field
    assert enhanced["noisy_frames"] == 0
    assert enhanced["interior_noise"] < 0.5 * sun["interior_noise"]
    assert enhanced["late_max_speed"] < 0.05  # the floor of the tank at rest
    assert abs(enhanced["bottom_pressure_error"]) < 0.01
    assert np.isfinite(sun["worst_frame_noise"])
