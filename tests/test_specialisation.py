"""A scene compiles only the physics it uses: the lowered step of a fixed tank without probes,
shifting or Neumann walls contains none of those operations, and one that uses them does."""

import re

import jax

from jaxmps import scenes
from jaxmps.core.motion import Sway
from jaxmps.core.probes import PressureProbe
from jaxmps.core.step import step

OPTIONAL = {"motion", "probes", "shifting", "neumann"}


def compiled_scopes(scene) -> set[str]:
    """Named scopes (jax.named_scope in step.py / boundary.py) present in the lowered step, at
    any depth (the step's stages are scopes too: "explicit/motion/...")."""
    text = (
        jax.jit(step, static_argnums=0)
        .lower(scene.config, scene.params, scene.state)
        .as_text(debug_info=True)
    )
    paths = re.findall(r"step\)/((?:[a-z_]+/)+)", text)
    return {scope for path in paths for scope in path.split("/") if scope}


def test_fixed_classic_tank_compiles_no_optional_physics():
    scopes = compiled_scopes(
        scenes.hydrostatic(l0=0.05, method="classic", collision=False, settle=0)
    )
    assert not scopes & (OPTIONAL | {"collision"}), scopes


def test_moving_tank_with_probes_compiles_them():
    scene = scenes.sloshing(
        length=0.4,
        depth=0.2,
        l0=0.04,
        motion=Sway(0.01, 6.0),
        probes=[PressureProbe("p", 0.0, 0.1)],
        method="sun",
    )
    assert OPTIONAL <= compiled_scopes(scene)


def test_multigrid_step_calls_no_library_kernels():
    """The compiled step of a multigrid scene contains no custom call (LAPACK and the like):
    measured, one `jnp.linalg.inv` of the 35 x 35 coarsest level cost ~14 ms of a
    5k dam-break step by stalling XLA:CPU's concurrent execution of the rest of it."""
    scene = scenes.dam_break(l0=0.146 / 8, method="sun", preconditioner="multigrid")
    text = (
        jax.jit(step, static_argnums=0)
        .lower(scene.config, scene.params, scene.state)
        .compile()
        .as_text()
    )
    assert "custom-call" not in text, re.findall(r'custom_call_target="([^"]+)"', text)
