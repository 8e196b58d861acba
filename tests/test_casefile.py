"""Case files: shipped cases build, TOML round trips, bad files are explained, `jaxmps run`."""

import json
import pathlib

import numpy as np
import pytest

from jaxmps import scenes
from jaxmps.app import casefile, cli
from jaxmps.app.casefile import CaseError
from jaxmps.driver import io

CASES = sorted(
    (pathlib.Path(__file__).parents[1] / "experiments" / "validation" / "cases").glob("*.toml")
)


def test_validation_cases_are_shipped():
    names = {p.name for p in CASES}
    for name in ("dam_break.toml", "lobovsky.toml", "hydrostatic.toml", "sloshing_sway.toml"):
        assert name in names


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.stem)
def test_shipped_case_builds_its_scene(path):
    case = casefile.load_case(path)
    assert casefile.loads_case(casefile.case_to_toml(case), case.base_dir) == case
    for entry in case.experiment:
        assert pathlib.Path(case.experiment_path(entry)).exists(), entry["file"]
    scene = casefile.build_scene(case)
    names = {p.name for p in scene.config.probes}
    assert {e["probe"] for e in case.experiment} <= names
    assert scene.config.n_fluid > 0


def test_scene_to_toml_to_scene_gives_identical_config(tiny_case, tmp_path):
    text = tiny_case().read_text().replace("[output]", "[config]\ncollision = false\n\n[output]")
    text = text.replace("[[probes]]", "[params]\ngamma = 0.3\n\n[[probes]]", 1)
    case = casefile.loads_case(text, str(tmp_path))
    path = casefile.write_case(case, tmp_path / "back.toml")
    back = casefile.load_case(path)
    assert back == case
    a, b = casefile.build_scene(case), casefile.build_scene(back)
    assert a.config == b.config and not a.config.method.collision
    assert a.params.to_dict() == b.params.to_dict()
    np.testing.assert_array_equal(a.state.position, b.state.position)


def test_cli_sloshing_case_round_trips_with_its_motion():
    """The CLI's sloshing defaults (a sway at T1, five gauges) become an explicit case."""
    overrides = scenes.command_line("sloshing", cli.parse_overrides("sloshing", ["amplitude=0.01"]))
    motion, probes = overrides.pop("motion"), overrides.pop("probes")
    case = casefile.case_from_overrides(
        "sloshing", overrides, l0=0.05, motion=motion, probes=probes
    )
    back = casefile.loads_case(casefile.case_to_toml(case))
    assert back == case and back.motion["type"] == "sway"
    assert casefile.motion_object(back.motion) == motion
    assert casefile.probe_objects(back.probes) == tuple(probes)


@pytest.mark.parametrize(
    "text, message",
    [
        ('scene = "dam-brake"', r"unknown scene 'dam-brake'; allowed: dam-break,"),
        ('method = "sun"', r'needs scene = "<name>"'),
        ('scene = "dam-break"\nmethod = "modern"', r"unknown method 'modern'; allowed: classic"),
        ('scene = "dam-break"\nt_end = -1', r"t_end must be > 0"),
        ('scene = "dam-break"\nspeed = 1', r"unknown key 'speed' in the case file; allowed: "),
        ('[scene]\nname = "dam-break"\nwidht = 0.1', r"unknown key 'widht' in \[scene\].*width"),
        ('[scene]\nname = "dam-break"\ngamma = 0.1', r"'gamma' .*\(a \[params\] key\)"),
        ('scene = "dam-break"\n[config]\ncolision = true', r"unknown key 'colision'.*collision"),
        ('scene = "dam-break"\n[config]\ncollision = "yes"', r"collision must be true or false"),
        ('scene = "dam-break"\n[params]\nrho = 1.0', r"'rho' in \[params\] \(a \[scene\] key\)"),
        ('scene = "sloshing"\n[motion]\ntype = "roll"', r"type must be one of: heave, pitch"),
        ('scene = "sloshing"\n[motion]\ntype = "sway"\namplitude = 0.1', r"one of omega"),
        ('scene = "sloshing"\n[[probes]]\ntype = "level"\nx = 0.1', r"#1 needs name"),
        ('scene = "dam-break"\n[output]\nsave_every = 0', r"save_every must be an integer >= 1"),
        ('scene = "dam-break"\n[[experiment]]\nprobe = "p"', r"needs file"),
        ('scene = "dam-break"\n[', r"not valid TOML"),
    ],
)
def test_bad_case_files_are_explained(text, message):
    with pytest.raises(CaseError, match=message):
        casefile.loads_case(text)


def test_geometry_refused_by_the_scene_is_a_case_error():
    with pytest.raises(CaseError, match="invalid scene 'dam-break': .*wider than the tank"):
        casefile.build_scene(
            casefile.loads_case('[scene]\nname = "dam-break"\nwidth = 0.9\ntank_width = 0.5')
        )
    with pytest.raises(CaseError, match="takes no \\[motion\\]"):
        casefile.build_scene(
            casefile.loads_case(
                'scene = "hydrostatic"\n[motion]\ntype = "sway"\namplitude = 0.1\nomega = 1.0'
            )
        )


def test_cli_runs_a_case_file_with_json_summary(tiny_case, tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(["run", str(tiny_case()), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    summary = json.loads(captured.out)  # nothing but the JSON on stdout
    assert summary["frames"] == 6 and summary["steps"] == 10
    assert "10/10" in captured.err  # the progress bar (on stderr) reached the last step
    for key in ("result", "paraview", "snapshots", "probes", "diagnostics"):
        assert pathlib.Path(summary["files"][key]).stat().st_size > 0
    r = io.load(out / "result.h5")
    back = casefile.loads_case(r.case)
    assert back.scene == "hydrostatic" and back.probes[0]["name"] == "p_bottom"
    assert pathlib.Path(back.experiment[0]["file"]).is_absolute()


def test_cli_set_on_a_case_file_is_checked(tiny_case):
    with pytest.raises(SystemExit, match="unknown parameter 'colision'"):
        cli.main(["run", str(tiny_case()), "--set", "colision=false"])
