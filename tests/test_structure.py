"""The package's import structure: no import cycle between its modules, and no module that
reaches into another module's private names (a leading underscore) or into a private module
of another package."""

from __future__ import annotations

import ast
import pathlib
import re

import jaxmps

ROOT = pathlib.Path(jaxmps.__file__).parent


def _modules() -> dict[str, pathlib.Path]:
    mods = {}
    for path in ROOT.rglob("*.py"):
        parts = ("jaxmps", *path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _imports(name: str, path: pathlib.Path, mods: dict) -> list[tuple[str, str]]:
    """(imported module, imported name or '') for every jaxmps import in the file, at any
    depth (imports inside functions close cycles too)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(a.name, "") for a in node.names if a.name.startswith("jaxmps")]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            if base.startswith("jaxmps"):
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    found.append((sub, "") if sub in mods else (base, a.name))
    return found


def test_no_import_cycle_between_modules():
    mods = _modules()
    graph = {
        name: {m for m, _ in _imports(name, path, mods) if m in mods and m != name}
        for name, path in mods.items()
    }
    state: dict[str, int] = {}
    cycles = []

    def visit(node, trail):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(trail[trail.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert not cycles, " ; ".join(" -> ".join(c) for c in cycles)


LAYERS = ["core", "driver", "post", "scenes", "app"]


def test_each_layer_imports_only_the_layers_before_it():
    """core, driver, post, scenes, app: a module imports its own layer or earlier ones."""
    mods = _modules()

    def layer(module: str) -> int:
        parts = module.split(".")
        return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else len(LAYERS)

    wrong = [
        f"{name} imports {module}"
        for name, path in mods.items()
        for module, _ in _imports(name, path, mods)
        if module in mods and layer(module) > layer(name)
    ]
    assert not wrong, "; ".join(wrong)


def test_no_private_imports_across_modules():
    mods = _modules()
    crossing = []
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for module, imported in _imports(name, path, mods):
            if imported.startswith("_") and module != name:
                crossing.append(f"{name} imports {module}.{imported}")
            private = [p for p in module.split(".") if p.startswith("_")]
            if private and not module.startswith(package + "."):
                crossing.append(f"{name} imports the private module {module}")
    assert not crossing, "; ".join(crossing)


def test_import_leaves_jax_configuration_alone_and_a_float64_scene_enables_x64():
    """In a fresh process: `import jaxmps` keeps x64 off; a float32 scene keeps it off; a
    float64 scene switches it on and says so on the jaxmps logger."""
    import subprocess
    import sys

    code = (
        "import jax, jaxmps\n"
        "print(jax.config.read('jax_enable_x64'))\n"
        "s = jaxmps.scenes.hydrostatic(l0=0.05, dtype='float32')\n"
        "print(jax.config.read('jax_enable_x64'), s.state.position.dtype)\n"
        "s = jaxmps.scenes.hydrostatic(l0=0.05)\n"
        "print(jax.config.read('jax_enable_x64'), s.state.position.dtype)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"}
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert run.stdout.split("\n")[:3] == ["False", "False float32", "True float64"]
    assert "jax_enable_x64" in run.stderr


def test_the_module_map_in_docs_names_every_module():
    """docs/architecture.md lists every module of the package, and no module that is gone."""
    text = (ROOT.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    named = set(re.findall(r"`(jaxmps/[\w/]+\.py|jaxmps/scenes/)`", text))
    modules = [
        p
        for p in ROOT.rglob("*.py")
        if "scenes" not in p.parts and (p.name != "__init__.py" or p.parent == ROOT)
    ]
    files = {str(p.relative_to(ROOT.parent)) for p in modules} | {"jaxmps/scenes/"}
    assert files - named == set(), f"missing from docs/architecture.md: {files - named}"
    assert named - files == set(), f"named in docs/architecture.md but absent: {named - files}"
