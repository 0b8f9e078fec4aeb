"""The package's shape: no import circles, layers imported only downwards, a lazy command line.

The import graph is read from the source (ast): every ``import`` and ``from ... import`` in
every module of ``cutforce/``, at module level, in functions and under ``TYPE_CHECKING``
alike. The real-machine commands are run in a subprocess with ``python -X importtime`` to
see what they load.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import click
import pytest

import cutforce
from cutforce.cli import COMMANDS, main

PACKAGE = Path(cutforce.__file__).parent

#: The layers, lowest first. A node may import nodes of its own or a lower layer only.
LAYERS: tuple[frozenset[str], ...] = tuple(frozenset(layer) for layer in (
    {"_version", "trace", "models", "methods", "batch"},
    {"stage", "io"},
    {"machine"},
    {"friction", "identification", "simulation"},
    {"observers"},
    {"evaluation"},
    {"estimation"},
    {"monitoring"},
    {"live"},
    {"studies"},
    {"reporting"},
    {"demo", "live_demo"},
    {"cli"},
    {"__init__", "__main__"},
))
#: Imports allowed to run from a lower layer up: (importer, imported), each with its reason.
UPWARD: dict[tuple[str, str], str] = {}


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every cutforce module (or package) a source file imports, resolved to its name."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("cutforce"))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            if not base.startswith("cutforce"):
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if module_path(sub) is not None else base)
    return found


def module_path(name: str) -> Path | None:
    rel = Path(*name.split(".")[1:])
    for candidate in (PACKAGE / rel.with_suffix(".py"), PACKAGE / rel / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def node_of(name: str) -> str:
    """The top-level module or subpackage a module belongs to (``__init__`` for the root)."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def layer_of(node: str) -> int:
    for k, layer in enumerate(LAYERS):
        if node in layer:
            return k
    raise AssertionError(f"cutforce.{node} is in no layer of tests/test_structure.py")


SOURCES = sorted(PACKAGE.rglob("*.py"))
GRAPH = {module_name(p): imports_of(p) for p in SOURCES}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The elementary cycles found by depth-first search (one per back edge)."""
    found, state, stack = [], {}, []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 1:
                found.append([*stack[stack.index(m):], m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(edges):
        if n not in state:
            visit(n)
    return found


def test_every_node_has_a_layer():
    for name in GRAPH:
        layer_of(node_of(name))


def test_no_import_circle_between_top_level_modules_and_packages():
    edges: dict[str, set[str]] = defaultdict(set)
    for name, targets in GRAPH.items():
        for target in targets:
            a, b = node_of(name), node_of(target)
            if a != b:
                edges[a].add(b)
    assert cycles(edges) == []


def test_no_import_circle_inside_a_package():
    edges: dict[str, set[str]] = defaultdict(set)
    for name, targets in GRAPH.items():
        package = name.rpartition(".")[0]
        for target in targets:
            if node_of(target) != node_of(name):
                continue
            if target == package and module_path(name).name != "__init__.py":
                continue  # a submodule implicitly runs its own package's __init__
            edges[name].add(target)
    assert cycles(edges) == []


def test_layers_import_only_downwards():
    upward = set()
    for name, targets in GRAPH.items():
        for target in targets:
            a, b = node_of(name), node_of(target)
            if layer_of(b) > layer_of(a):
                upward.add((a, b))
    assert upward <= set(UPWARD), sorted(upward - set(UPWARD))
    assert len(UPWARD) <= 2


def test_no_library_module_uses_the_command_line_or_rich():
    for path in SOURCES:
        name = module_name(path)
        if node_of(name) in ("cli", "__main__"):
            continue
        for target in GRAPH[name]:
            assert node_of(target) != "cli", f"{name} imports {target}"
        text = path.read_text(encoding="utf-8")
        assert "import click" not in text, name
        assert "from rich" not in text, name
        assert "import rich" not in text, name


def test_the_lazy_public_api_is_the_type_stub_and_every_name_loads():
    stub = ast.parse((PACKAGE / "__init__.pyi").read_text(encoding="utf-8"))
    stubbed = {a.asname for node in stub.body if isinstance(node, ast.ImportFrom)
               for a in node.names}
    assert stubbed == set(cutforce.__all__)
    for name in cutforce.__all__:
        assert getattr(cutforce, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = cutforce.nope
    # what the README's example needs is there
    assert {"load_machine", "read_trace", "identify", "build_friction_map", "estimate_force",
            "score"} <= set(cutforce.__all__)


# -- the command line ------------------------------------------------------------------------


def test_every_listed_command_loads_and_its_help_line_is_the_commands_own():
    for name, (target, first_line) in COMMANDS.items():
        module, _, attribute = target.partition(":")
        command = getattr(__import__(module, fromlist=[attribute]), attribute)
        assert command.name == name
        stand_in = click.Command(name, help=first_line)
        for limit in (45, 1000):
            assert stand_in.get_short_help_str(limit) == command.get_short_help_str(limit)
    assert sorted(main.list_commands(None)) == sorted(COMMANDS)


REAL_MACHINE_PATH = ("cutforce.simulation", "cutforce.studies", "cutforce.demo",
                     "cutforce.reporting")


def imported_modules(*args: str, cwd: Path | None = None) -> tuple[set[str], str]:
    """Run ``python -X importtime -m cutforce ARGS``; return the modules it imported, stdout."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "cutforce", *args],
                          capture_output=True, text=True, cwd=cwd, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    names = set()
    for line in done.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            names.add(line.rsplit("|", 1)[1].strip())
    return names, done.stdout


@pytest.mark.parametrize("args", [("--help",), ("estimate", "--help"), ("friction", "--help"),
                                  ("inspect", "--help"), ("identify", "--help"),
                                  ("live", "--help"), ("monitor", "--help")])
def test_help_of_the_real_machine_commands_loads_no_study_code(args):
    names, out = imported_modules(*args)
    assert "Usage:" in out
    loaded = sorted(n for n in names if n.startswith(REAL_MACHINE_PATH))
    assert loaded == []
    if args[0] in ("--help", "estimate"):
        # the fast paths load none of the numerics either
        assert not {"numpy", "scipy", "numba", "pyarrow"} & names


def test_the_real_machine_chain_loads_no_study_code(tmp_path):
    """identify → friction → estimate → monitor on files, each in its own process."""
    from cutforce.io import save_trace
    from cutforce.simulation import catalog_machine, load_preset, simulate

    cfg = load_preset("paper2016")
    machine = catalog_machine(cfg)
    (tmp_path / "machine.toml").write_text(
        f"[drive]\ntorque_constant = {machine.torque_constant!r}\n"
        f"screw_lead = {machine.screw_lead!r}\ncurrent_loop_bandwidth = {machine.omega_cc!r}\n"
        f"[signals]\nsample_period = {cfg.timing.sample_period!r}\n", encoding="utf-8")
    save_trace(simulate(cfg, "sweep", seed=3, duration=4.0).without_truth(),
               tmp_path / "sweep.parquet")
    for k in range(1, 4):
        save_trace(simulate(cfg, "idle", spindle_speed=7000, run=k, seed=k,
                            duration=0.1).without_truth(), tmp_path / f"idle{k}.parquet")
    save_trace(simulate(cfg, "cut", spindle_speed=7000, run=4, seed=4,
                        duration=0.1).without_truth(), tmp_path / "cut.parquet")
    m = ("--machine", "machine.toml")
    steps = [("inspect", "sweep.parquet", *m),
             ("identify", "sweep.parquet", *m, "-o", "stage.toml"),
             ("friction", "idle1.parquet", "idle2.parquet", "idle3.parquet", *m,
              "--stage", "stage.toml", "--discard", "1", "-o", "friction.parquet"),
             ("estimate", "cut.parquet", *m, "--stage", "stage.toml",
              "--friction", "friction.parquet", "-o", "force.csv"),
             ("monitor", "cut.parquet", *m, "--stage", "stage.toml", "--friction",
              "friction.parquet", "--method", "medob", "--spindle-speed", "7000", "--flutes",
              "2", "-o", "events.jsonl")]
    for step in steps:
        names, _ = imported_modules(*step, cwd=tmp_path)
        assert sorted(n for n in names if n.startswith(REAL_MACHINE_PATH)) == [], step[0]
    assert (tmp_path / "force.csv").is_file()
    assert (tmp_path / "events.jsonl").is_file()


# -- the method registry ---------------------------------------------------------------------


def test_every_registered_method_builds_its_own_observer():
    from cutforce.methods import METHODS, PAPER_METHODS, get_method
    from cutforce.observers import OBSERVERS, ForceObserver, make_observer
    from cutforce.stage import StageParameters

    assert tuple(OBSERVERS) == tuple(METHODS)
    assert PAPER_METHODS == ("thrust", "dob", "medob")
    stage = StageParameters(torque_constant=0.5, screw_lead=0.005, motor_inertia=1e-4,
                            table_mass=20.0, stiffness=1e8)
    for name, method in METHODS.items():
        cls = method.observer_class()
        assert issubclass(cls, ForceObserver)
        assert cls.method == name
        assert isinstance(make_observer(name, stage), cls)
    with pytest.raises(ValueError, match=r"unknown observer method 'nope'; expected one of"):
        get_method("nope")
    with pytest.raises(ValueError, match="unknown observer method"):
        make_observer("nope", stage)
