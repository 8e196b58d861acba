"""Case files: a scene described in TOML, read with `tomllib` and written back.

    method = "enhanced"          # a preset of jaxmps.core.presets (default: enhanced)
    l0 = 0.0073                  # particle spacing [m] (default: the scene's)
    dt = 1e-4                    # time step [s] (default: Courant / viscous limit)
    t_end = 0.3                  # simulated time [s] (default: per scene)

    [scene]                      # the scene and keyword arguments of its function
    name = "dam-break"           # a name of jaxmps.scenes.SCENES
    width = 0.146
    [config]                     # Config switches (the keys `--set` accepts)
    collision = true
    [params]                     # differentiable parameters: gamma, shift_coefficient
    gamma = 0.1
    [motion]                     # one tank motion: sway | heave | pitch
    type = "sway"
    amplitude = 0.01
    period = 1.3                 # or omega [rad/s]
    [[probes]]                   # pressure (x, y, radius) or level (x, width) gauges
    type = "pressure"
    name = "wall"
    x = 0.0
    y = 0.1
    [output]
    dir = "results/my-case"
    save_interval = 0.02         # seconds between frames (or save_every: steps, fixed dt)
    [[experiment]]               # measured records to overlay on `jaxmps plot`
    file = "data/zhou_1999_p2.csv"      # inside this case file's folder
    probe = "P2"                 # the probe it is drawn with
    time_offset = 3.29           # plotted at t * time_scale - time_offset,
    value_scale = 1.0            # v * value_scale + value_offset

A scene without keywords may be named at the top instead: scene = "dam-break" (TOML allows
a key or a table of one name, not both). Unknown keys and values of the wrong type are
refused with a `CaseError` naming the key and what is allowed. `case_to_toml` writes a case
back; loading that text gives the same `Case` and so the same `Config`.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import stat
import tomllib
from dataclasses import dataclass, field

import numpy as np
import tomli_w

from jaxmps import scenes
from jaxmps.core.config import FLAT_KEYS, is_real
from jaxmps.core.config import default as config_default
from jaxmps.core.presets import DEFAULT, PARAM_KEYS, PRESETS

# Config fields a user may set (the rest are sizes and topology that the scene decides)
CONFIG_KEYS = {
    key
    for key in FLAT_KEYS
    if key
    not in (
        "n_fluid",
        "n_wall",
        "n_dummy",
        "l0",
        "domain_lo",
        "domain_hi",
        "dummy_owner",
        "wall_dummies",
    )
}
TOP_KEYS = ("scene", "method", "l0", "dt", "t_end", "description")
TABLES = ("scene", "config", "params", "motion", "probes", "output", "experiment")
MOTION_FIELDS = {
    "sway": ("amplitude", "omega", "period", "phase", "ramp"),
    "heave": ("amplitude", "omega", "period", "phase", "ramp"),
    "pitch": ("amplitude", "omega", "period", "phase", "ramp", "pivot"),
}
PROBE_FIELDS = {"pressure": ("name", "x", "y", "radius"), "level": ("name", "x", "width")}
OUTPUT_KEYS = ("dir", "save_every", "save_interval")
EXPERIMENT_KEYS = (
    "file",
    "probe",
    "label",
    "time_scale",
    "time_offset",
    "value_scale",
    "value_offset",
)


class CaseError(ValueError):
    """A case file (or a `--set`) names an unknown key or gives a bad value."""


def scene_keys(name_or_fn) -> list[str]:
    """Keyword arguments of a scene function that a case's [scene] table may set."""
    fn = scenes.SCENES[name_or_fn] if isinstance(name_or_fn, str) else name_or_fn
    skip = ("options", "l0", "dt", "method", "motion", "probes")
    return [p for p in inspect.signature(fn).parameters if p not in skip]


def allowed_override_keys(scene_name: str) -> set[str]:
    """Every key `--set key=value` accepts for `scene_name`: scene keywords, Config switches,
    Params (gamma, shift_coefficient), and for sloshing the sway shorthands."""
    allowed = set(scene_keys(scene_name)) | CONFIG_KEYS | set(PARAM_KEYS)
    allowed -= {"motion", "probes"}
    allowed |= set(scenes.shorthands(scene_name))
    return allowed


def _choices(allowed) -> str:
    return ", ".join(sorted(allowed))


def _check_keys(where: str, table: dict, allowed, hint: dict | None = None) -> None:
    for key in table:
        if key not in allowed:
            extra = f" ({hint[key]})" if hint and key in hint else ""
            raise CaseError(f"unknown key {key!r} in {where}{extra}; allowed: {_choices(allowed)}")


def _check_number(where: str, key: str, v, positive: bool = False) -> float:
    if not is_real(v) or not math.isfinite(v):
        raise CaseError(f"{where} {key} must be a number, got {v!r}")
    if positive and not v > 0:
        raise CaseError(f"{where} {key} must be > 0, got {v!r}")
    return v


def _check_config_value(key: str, v) -> None:
    default = config_default(key)
    where = "[config]"
    if isinstance(default, bool):
        if not isinstance(v, bool):
            raise CaseError(f"{where} {key} must be true or false, got {v!r}")
    elif isinstance(default, int):
        if not isinstance(v, int) or isinstance(v, bool):
            raise CaseError(f"{where} {key} must be an integer, got {v!r}")
    elif isinstance(default, float) or default is None:
        _check_number(where, key, v)
    elif isinstance(default, str):
        if not isinstance(v, str):
            raise CaseError(f"{where} {key} must be a string, got {v!r}")


@dataclass
class Case:
    """A scene and how to run it, as read from (or written to) a TOML case file.

    scene: a jaxmps.scenes.SCENES name; method: a preset name; l0, dt, t_end: numbers or
    None (the scene's defaults); scene_kwargs: keywords of the scene function; config /
    params: overrides of Config fields and of gamma / shift_coefficient; motion: {"type":
    ..., fields} or None; probes: a list of {"type": "pressure" | "level", ...} or None (the
    scene's own probes); output: {"dir", "save_every" or "save_interval"}; experiment:
    records to overlay on plots; base_dir: the directory relative experiment paths are read
    from.
    """

    scene: str
    method: str = DEFAULT
    l0: float | None = None
    dt: float | None = None
    t_end: float | None = None
    description: str | None = None
    scene_kwargs: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    motion: dict | None = None
    probes: list | None = None
    output: dict = field(default_factory=dict)
    experiment: list = field(default_factory=list)
    base_dir: str = field(default=".", compare=False)
    confined: bool = field(default=False, compare=False)  # records only from base_dir's tree
    allowed: frozenset = field(default=frozenset(), compare=False)  # ... or these files

    @property
    def run_t_end(self) -> float:
        """t_end, or the scene's default."""
        return self.t_end if self.t_end is not None else scenes.default_t_end(self.scene)

    def experiment_path(self, entry: dict) -> str:
        """The data file of an [[experiment]] entry (relative to the case file's directory).
        A case read from a file (`load_case`) may name only files inside the folder tree of
        the case file (links followed), or files the user allowed by name on the command
        line (`--allow-record`): a case file from elsewhere cannot make jaxmps read, say,
        a key file. Raises CaseError otherwise."""
        path = os.path.normpath(os.path.join(self.base_dir, entry["file"]))
        real = os.path.realpath(path)
        root = os.path.realpath(self.base_dir)
        if self.confined and os.path.commonpath([real, root]) != root and real not in self.allowed:
            raise CaseError(
                f"[[experiment]] file {entry['file']!r} lies outside the case file's folder "
                f"{self.base_dir}: put the record in that folder (or below it), or allow it "
                f"with --allow-record {real}"
            )
        return path

    def resolved(self) -> Case:
        """A copy with absolute experiment paths (to store beside a result)."""
        exp = [dict(e, file=os.path.abspath(self.experiment_path(e))) for e in self.experiment]
        return dataclasses.replace(self, experiment=exp, base_dir=".")


# ----------------------------------------------------------------------------- reading
def parse_case(data: dict, base_dir: str = ".") -> Case:
    """A `Case` from the dict of a parsed TOML file; raises CaseError on unknown keys and bad
    values."""
    _check_keys("the case file", data, (*TOP_KEYS, *TABLES))
    value = data.get("scene")
    scene_table: dict = {}
    if isinstance(value, dict):  # [scene] with name = "..." and the scene's keywords
        scene_table = dict(value)
        value = scene_table.pop("name", None)
    if not isinstance(value, str):
        raise CaseError(
            'the case file needs scene = "<name>" at the top, or name = "<name>" in its '
            f"[scene] table; allowed: {_choices(scenes.SCENES)}"
        )
    name = value
    if name not in scenes.SCENES:
        raise CaseError(f"unknown scene {name!r}; allowed: {_choices(scenes.SCENES)}")
    method = data.get("method", DEFAULT)
    if method not in PRESETS:
        raise CaseError(f"unknown method {method!r}; allowed: {_choices(PRESETS)}")
    top = {}
    for key in ("l0", "dt", "t_end"):
        if key in data:
            top[key] = _check_number("", key, data[key], positive=True)
    description = data.get("description")
    if description is not None and not isinstance(description, str):
        raise CaseError(f"description must be a string, got {description!r}")

    tables = {}
    for key in ("config", "params", "output"):
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise CaseError(f"{key} must be a table [{key}], got {value!r}")
        tables[key] = value
    skeys = scene_keys(name)
    hint = {k: "a [config] key" for k in CONFIG_KEYS}
    hint |= {k: "a [params] key" for k in PARAM_KEYS}
    hint |= {k: "set it in the [motion] table" for k in scenes.shorthands(name)}
    hint |= {"motion": "a [motion] table", "probes": "a [[probes]] table"}
    _check_keys(f"[scene] of {name!r}", scene_table, ["name", *skeys], hint)
    for key, v in scene_table.items():
        _check_number(f"[scene] of {name!r}:", key, v)
    chint = {k: "a [scene] key" for k in skeys} | {k: "a [params] key" for k in PARAM_KEYS}
    _check_keys("[config]", tables["config"], sorted(CONFIG_KEYS - {"probes"}), chint)
    for key, v in tables["config"].items():
        _check_config_value(key, v)
    phint = {k: "a [scene] key" for k in skeys} | {k: "a [config] key" for k in CONFIG_KEYS}
    _check_keys("[params]", tables["params"], PARAM_KEYS, phint)
    for key, v in tables["params"].items():
        _check_number("[params]", key, v)
    _check_keys("[output]", tables["output"], OUTPUT_KEYS)
    out = tables["output"]
    if "dir" in out and not isinstance(out["dir"], str):
        raise CaseError(f"[output] dir must be a string, got {out['dir']!r}")
    if "save_every" in out and (
        not isinstance(out["save_every"], int)
        or isinstance(out["save_every"], bool)
        or out["save_every"] < 1
    ):
        raise CaseError(f"[output] save_every must be an integer >= 1, got {out['save_every']!r}")
    interval = out.get("save_interval")
    if interval is not None and not (
        isinstance(interval, (int, float))
        and not isinstance(interval, bool)
        and math.isfinite(interval)
        and interval > 0
    ):
        raise CaseError(f"[output] save_interval must be seconds > 0, got {interval!r}")
    if interval is not None and "save_every" in out:
        raise CaseError("[output] give save_every (steps) or save_interval (seconds), not both")

    return Case(
        scene=name,
        method=method,
        description=description,
        scene_kwargs=scene_table,
        config=dict(tables["config"]),
        params=dict(tables["params"]),
        motion=_parse_motion(data.get("motion")),
        probes=_parse_probes(data.get("probes")),
        output=dict(out),
        experiment=_parse_experiment(data.get("experiment")),
        base_dir=base_dir,
        **top,
    )


def _typed_table(where: str, value, fields: dict) -> tuple[str, dict]:
    """(type, the other keys) of a table with a `type` key from `fields`, whose keys must be
    among fields[type]."""
    if not isinstance(value, dict):
        raise CaseError(f"{where} must be a table, got {value!r}")
    kind = value.get("type")
    if kind not in fields:
        raise CaseError(f"{where} type must be one of: {_choices(fields)}; got {kind!r}")
    body = {k: v for k, v in value.items() if k != "type"}
    _check_keys(f"{where} (type {kind!r})", body, fields[kind])
    return kind, body


def _parse_motion(value) -> dict | None:
    if value is None:
        return None
    if isinstance(value, list):
        if len(value) != 1:
            raise CaseError(f"a case has one tank motion; [[motion]] appears {len(value)} times")
        value = value[0]
    kind, body = _typed_table("[motion]", value, MOTION_FIELDS)
    for key in ("amplitude",):
        if key not in body:
            raise CaseError(f"[motion] needs {key}")
    if ("omega" in body) == ("period" in body):
        raise CaseError("[motion] needs exactly one of omega [rad/s] or period [s]")
    for key, v in body.items():
        if key == "pivot":
            if not (isinstance(v, list) and len(v) == 2 and all(is_real(c) for c in v)):
                raise CaseError(f"[motion] pivot must be [x, y] in metres, got {v!r}")
        else:
            _check_number("[motion]", key, v, positive=key in ("omega", "period"))
    return {"type": kind, **body}


def _parse_probes(value) -> list | None:
    if value is None:
        return None
    if not isinstance(value, list):
        raise CaseError("probes must be an array of tables: [[probes]]")
    out = []
    for k, p in enumerate(value):
        where = f"[[probes]] #{k + 1}"
        kind, body = _typed_table(where, p, PROBE_FIELDS)
        required = ("name", "x", "y") if kind == "pressure" else ("name", "x")
        for key in required:
            if key not in body:
                raise CaseError(f"{where} needs {key}")
        if not isinstance(body["name"], str):
            raise CaseError(f"{where} name must be a string, got {body['name']!r}")
        for key, v in body.items():
            if key != "name":
                _check_number(where, key, v, positive=key in ("radius", "width"))
        out.append({"type": kind, **body})
    return out


def _parse_experiment(value) -> list:
    if value is None:
        return []
    entries = [value] if isinstance(value, dict) else value
    if not isinstance(entries, list):
        raise CaseError("experiment must be a table [experiment] or [[experiment]] tables")
    out = []
    for k, e in enumerate(entries):
        where = f"[experiment] #{k + 1}"
        if not isinstance(e, dict):
            raise CaseError(f"{where} must be a table, got {e!r}")
        _check_keys(where, e, EXPERIMENT_KEYS)
        for key in ("file", "probe"):
            if not isinstance(e.get(key), str):
                raise CaseError(f"{where} needs {key} = a string")
        if "label" in e and not isinstance(e["label"], str):
            raise CaseError(f"{where} label must be a string")
        for key in ("time_scale", "time_offset", "value_scale", "value_offset"):
            if key in e:
                _check_number(where, key, e[key])
        out.append(dict(e))
    return out


def loads_case(text: str, base_dir: str = ".") -> Case:
    """A `Case` from TOML text (see the module docstring)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"not valid TOML: {exc}") from None
    return parse_case(data, base_dir)


def load_case(path: str | os.PathLike, allowed=()) -> Case:
    """Read a TOML case file; relative experiment paths are taken from its directory, and
    every record must lie in its folder tree or be one of `allowed` (`Case.experiment_path`,
    checked here, before anything runs)."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise CaseError(f"cannot read case file {path!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise CaseError(
            f"case file {path!r} is not UTF-8 text (byte {exc.start}); save it as UTF-8"
        ) from None
    try:
        case = loads_case(text, os.path.dirname(os.path.abspath(path)))
        allowed = frozenset(os.path.realpath(a) for a in allowed)
        case = dataclasses.replace(case, confined=True, allowed=allowed)
        for entry in case.experiment:
            case.experiment_path(entry)
        return case
    except CaseError as exc:
        raise CaseError(f"{path}: {exc}") from None


# ----------------------------------------------------------------------------- building
def motion_object(spec: dict | None):
    """A jaxmps.core.motion object from a [motion] table (None stays None)."""
    from jaxmps.core.motion import Heave, Pitch, Sway

    if spec is None:
        return None
    body = {k: v for k, v in spec.items() if k != "type"}
    omega = body.pop("omega") if "omega" in body else 2 * math.pi / body.pop("period")
    cls = {"sway": Sway, "heave": Heave, "pitch": Pitch}[spec["type"]]
    if "pivot" in body:
        body["pivot"] = tuple(float(c) for c in body["pivot"])
    return cls(omega=omega, **body)


def probe_objects(specs: list | None) -> tuple | None:
    """Probe objects from [[probes]] tables (None: the scene's own probes)."""
    from jaxmps.core.probes import LevelProbe, PressureProbe

    if specs is None:
        return None
    out = []
    for p in specs:
        body = {k: v for k, v in p.items() if k != "type"}
        out.append((PressureProbe if p["type"] == "pressure" else LevelProbe)(**body))
    return tuple(out)


def scene_arguments(case: Case) -> dict:
    """Keyword arguments of the scene function for `case`."""
    kwargs = dict(case.scene_kwargs, **case.config, **case.params)
    kwargs.update(method=case.method)
    if case.l0 is not None:
        kwargs["l0"] = case.l0
    if case.dt is not None:
        kwargs["dt"] = case.dt
    if case.motion is not None:
        kwargs["motion"] = motion_object(case.motion)
    if case.probes is not None:
        kwargs["probes"] = probe_objects(case.probes)
    return kwargs


def build_scene(case: Case):
    """The `Scene` a case describes; a geometry the scene refuses raises CaseError."""
    if (
        case.motion is not None
        and "motion" not in inspect.signature(scenes.SCENES[case.scene]).parameters
    ):
        raise CaseError(f"scene {case.scene!r} takes no [motion]; only 'sloshing' moves its tank")
    try:
        return scenes.SCENES[case.scene](**scene_arguments(case))
    except (ValueError, TypeError) as exc:
        raise CaseError(f"invalid scene {case.scene!r}: {exc}") from None


def case_from_overrides(
    scene_name: str,
    overrides: dict,
    *,
    method: str = DEFAULT,
    l0: float | None = None,
    dt: float | None = None,
    t_end: float | None = None,
    motion=None,
    probes=None,
) -> Case:
    """A `Case` from the CLI's `--set` overrides (keys as `allowed_override_keys`): each key
    goes to [scene], [config] or [params]; motion and probe objects become tables."""
    case = Case(scene=scene_name, method=method, l0=l0, dt=dt, t_end=t_end)
    apply_overrides(case, overrides)
    case.motion = motion_table(motion)
    case.probes = None if probes is None else [probe_table(p) for p in probes]
    return case


def apply_overrides(case: Case, overrides: dict) -> None:
    """Route `key=value` overrides into the case's [scene], [config] and [params] tables."""
    allowed = allowed_override_keys(case.scene) - set(scenes.shorthands(case.scene))
    for key, value in overrides.items():
        if key not in allowed:
            raise CaseError(
                f"unknown parameter {key!r} for scene {case.scene!r}; allowed: " + _choices(allowed)
            )
        if key in CONFIG_KEYS:
            _check_config_value(key, value)
            case.config[key] = value
        elif key in PARAM_KEYS:
            case.params[key] = _check_number("", key, value)
        else:
            case.scene_kwargs[key] = _check_number("", key, value)


def apply_fitted(case: Case, values: dict) -> Case:
    """A copy of the case with calibrated values: "gamma" / "shift_coefficient" into
    [params], "motion.<field>" into [motion], and "time_offset" (simulation time of a record
    time t is t + offset) folded into every [[experiment]] entry's time_offset."""
    new = dataclasses.replace(
        case,
        params=dict(case.params),
        motion=None if case.motion is None else dict(case.motion),
        experiment=[dict(e) for e in case.experiment],
    )
    for key, value in values.items():
        if key == "time_offset":
            for e in new.experiment:
                e["time_offset"] = e.get("time_offset", 0.0) - float(value)
        elif key.startswith("motion."):
            if new.motion is None:
                raise CaseError(f"{key!r} was fitted but the case has no [motion]")
            field_name = key.split(".", 1)[1]
            if field_name == "omega":
                new.motion.pop("period", None)
            new.motion[field_name] = float(value)
        else:
            new.params[key] = float(value)
    return new


def motion_table(motion) -> dict | None:
    """A [motion] table from a Sway/Heave/Pitch object."""
    from jaxmps.core.motion import Heave, Pitch, Sway

    if motion is None:
        return None
    kinds = {Heave: "heave", Sway: "sway", Pitch: "pitch"}
    if type(motion) not in kinds:
        raise CaseError(f"a case file can hold sway, heave or pitch motions, not {motion!r}")
    out = {"type": kinds[type(motion)]}
    for f in dataclasses.fields(motion):
        v = np.asarray(getattr(motion, f.name)).tolist()
        out[f.name] = [float(c) for c in v] if isinstance(v, list) else float(v)
    return out


def probe_table(probe) -> dict:
    """A [[probes]] table from a PressureProbe/LevelProbe (unset radius/width left out)."""
    from jaxmps.core.probes import PressureProbe

    if isinstance(probe, PressureProbe):
        out = {"type": "pressure", "name": probe.name, "x": float(probe.x), "y": float(probe.y)}
        if probe.radius is not None:
            out["radius"] = float(probe.radius)
    else:
        out = {"type": "level", "name": probe.name, "x": float(probe.x)}
        if probe.width is not None:
            out["width"] = float(probe.width)
    return out


# ----------------------------------------------------------------------------- writing
def case_to_toml(case: Case) -> str:
    """TOML text of a case (written by tomli-w); `loads_case` reads it back to an equal
    Case."""
    doc: dict = {}
    if case.description:
        doc["description"] = case.description
    doc["method"] = case.method
    for key in ("l0", "dt", "t_end"):
        if getattr(case, key) is not None:
            doc[key] = getattr(case, key)
    doc["scene"] = {"name": case.scene, **case.scene_kwargs}
    for key in ("config", "params", "output"):
        if getattr(case, key):
            doc[key] = dict(getattr(case, key))
    if case.motion is not None:
        doc["motion"] = dict(case.motion)
    if case.probes:
        doc["probes"] = [dict(p) for p in case.probes]
    if case.experiment:
        doc["experiment"] = [dict(e) for e in case.experiment]
    try:
        return tomli_w.dumps(doc)
    except TypeError as exc:
        raise CaseError(f"cannot write the case to TOML: {exc}") from None


def write_case(case: Case, path: str | os.PathLike) -> str:
    """Write `case` to a TOML file; returns the path."""
    path = os.fspath(path)
    with open(path, "w", encoding="utf-8") as f:
        f.write(case_to_toml(case))
    return path


# ----------------------------------------------------------------------------- data
RECORD_LIMIT = 64 * 2**20  # bytes: a measured record larger than this is refused


def load_record(path: str) -> np.ndarray:
    """A measured record (M, 2+): CSV with '#' comments and an optional header line, or
    whitespace-separated columns (.dat). A path that is not a regular file or holds more than
    RECORD_LIMIT bytes is refused before it is read, and a line that is not numbers is named
    by its number, never by its content (a record may be any file the case names)."""
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise ValueError("it is not a regular file")
    if info.st_size > RECORD_LIMIT:
        raise ValueError(
            f"it holds {info.st_size / 2**20:.0f} MiB, more than a record's "
            f"{RECORD_LIMIT / 2**20:.0f} MiB"
        )
    with open(path, encoding="utf-8") as f:
        lines = [
            (k, ln) for k, ln in enumerate(f, 1) if ln.strip() and not ln.lstrip().startswith("#")
        ]
    delimiter = "," if lines and "," in lines[0][1] else None
    rows = []
    for i, (number, line) in enumerate(lines):
        try:
            rows.append([float(v) for v in line.split(delimiter)])
        except ValueError:
            if i == 0:
                continue  # a header
            raise ValueError(f"line {number} is not columns of numbers") from None
    if len({len(r) for r in rows}) > 1:
        raise ValueError("its lines have different numbers of columns")
    return np.array(rows, dtype=float).reshape(len(rows), len(rows[0]) if rows else 0)


def experiment_references(case: Case) -> tuple[dict, list[str]]:
    """{probe: (time, value, label)} of the case's [[experiment]] records (for
    plotting.probe_plot) and a list of warnings for files that could not be read.

    A record's time is t * time_scale - time_offset and its value v * value_scale +
    value_offset: that brings dimensionless or offset data onto the run's seconds and SI
    units (e.g. an elevation onto a level gauge's depth)."""
    refs, problems = {}, []
    for e in case.experiment:
        path = case.experiment_path(e)
        try:
            data = load_record(path)
        except UnicodeDecodeError:
            problems.append(f"experiment file {path!r} skipped: it is not UTF-8 text")
            continue
        except (OSError, ValueError) as exc:
            problems.append(f"experiment file {path!r} skipped: {exc}")
            continue
        if data.shape[0] == 0 or data.shape[1] < 2:
            problems.append(
                f"experiment file {path!r} skipped: it needs two columns (time, value) and at "
                f"least one row, found {data.shape[1] if data.size else 0} column(s) and "
                f"{data.shape[0]} row(s)"
            )
            continue
        t = data[:, 0] * e.get("time_scale", 1.0) - e.get("time_offset", 0.0)
        v = data[:, 1] * e.get("value_scale", 1.0) + e.get("value_offset", 0.0)
        refs[e["probe"]] = (t, v, e.get("label", os.path.basename(path)))
    return refs, problems
