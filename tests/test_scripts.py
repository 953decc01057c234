"""Smoke tests of ``scripts/``: the benchmarks, the CasADi peers and the file writers.

The scripts are not part of the package, so nothing else notices when a change of the
package breaks them (the restructure into subpackages broke several at once).  Fast here:
every script imports and parses ``--help``; every ``motionsketch_cli`` name it imports --
also in the code it runs in fresh interpreters (``bench.py``'s cold and cached compiles,
``bench_scale.py``'s child) -- exists; the peers' reading of a problem works, and their NLPs
build where CasADi is installed (the ``peers`` extra, not the ``test`` one).  Marked slow:
each script run end to end with its smallest arguments (:data:`QUICK`), what the scripts'
own docstrings show scaled down (the three that take a minute even so, :data:`HEAVY`, only
with ``MSKETCH_SCRIPTS=all``).
"""

from __future__ import annotations

import ast
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS_DIR = ROOT / "scripts"
SCRIPTS = sorted(p.stem for p in SCRIPTS_DIR.glob("*.py"))
PROBLEMS = ROOT / "problems"

#: The scripts that need CasADi to run (they import without it).
CASADI = ("peers", "peers_drift", "peers_dynamics", "peers_robots")
#: The scripts whose smallest run still takes a minute (cold compiles in fresh interpreters,
#: a Dask cluster interrupted and resumed): run end to end only with MSKETCH_SCRIPTS=all
#: (before publishing a table); the fast tests above check what they import, in every run.
HEAVY = ("bench", "bench_scale", "bench_sweep")

#: Each script's smallest run: arguments after ``python scripts/NAME.py`` ({tmp}: a fresh
#: folder).  A new script needs an entry here (test_every_script_has_a_smoke_run).
QUICK: dict[str, list[str]] = {
    "arm_chain": ["2", "--urdf", "--out", "{tmp}"],
    "bench": ["problems/brockett.yaml", "--runs", "1", "--N", "50", "--no-drift"],
    "bench_checker": ["--configurations", "50", "--runs", "1"],
    "bench_kinova": ["--phlame", "{tmp}", "--cases", "1"],
    "bench_latency": ["problems/two_link_vertical.yaml", "--runs", "1", "--no-cold"],
    "bench_mbm": ["--scenes", "table_pick", "--count", "1", "--ompl-time", "2"],
    "bench_phlame": ["--phlame", "{tmp}", "--pendulums", "1", "--kinova", "--kinova-obstacles",
                     "--digit", "--no-velocity-limits", "--no-torque-limits"],
    "bench_drift": ["double_integrator", "--runs", "1", "--N", "50"],
    "bench_torque": ["--limits", "2.5", "--points", "100", "--peer-nodes", "50"],
    "bench_forms": ["problems/two_link_vertical.yaml", "--runs", "1", "--N", "50"],
    "bench_scale": ["--links", "2", "2", "--runs", "1", "--points", "50", "--urdf-links", "2"],
    "bench_view": ["problems/brockett.yaml", "--runs", "1"],
    # six runs: its interruption waits for four result files before it sends SIGINT
    "bench_sweep": ["--repeat", "1", "--k", "100", "200", "300", "--points", "50", "60"],
    "k_reach": ["problems/brockett.yaml", "--N", "50", "--k", "300"],
    "peers": ["problems/brockett.yaml", "--N", "20", "--repeats", "1"],
    "peers_drift": ["double_integrator", "--N", "20", "--repeats", "1"],
    "peers_dynamics": ["--model", "double_pendulum", "--start", "3.14159", "0", "--goal",
                       "1.5708", "0", "--T", "1", "--N", "20"],
    "peers_robots": ["problems/panda_plane.yaml", "--N", "20", "--repeats", "1"],
    "reference_numbers": ["--worker", "{tmp}/numbers.json", "--only", "brockett/steady"],
}


def script(name: str):
    """The script ``name`` imported as the scripts import each other (by name, from
    ``scripts/``: bench imports peers, peers_drift imports from peers)."""
    if str(SCRIPTS_DIR) not in sys.path:
        sys.path.insert(0, str(SCRIPTS_DIR))
    return importlib.import_module(name)


def test_every_script_has_a_smoke_run():
    assert set(QUICK) == set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_the_script_imports_and_parses_help(name, monkeypatch, capsys):
    module = script(name)
    monkeypatch.setattr(sys, "argv", [f"{name}.py", "--help"])
    with pytest.raises(SystemExit) as exit_:
        module.main()
    assert exit_.value.code == 0
    assert "usage:" in capsys.readouterr().out


def _imports(tree: ast.AST) -> list[tuple[int, str, str | None]]:
    """(line, module, name or None) of every ``motionsketch_cli`` import in ``tree``, at any
    depth, and in every string constant that is Python importing it (code run in a fresh
    interpreter, ``python -c``)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == \
                "motionsketch_cli":
            out += [(node.lineno, node.module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            out += [(node.lineno, alias.name, None) for alias in node.names
                    if alias.name.split(".")[0] == "motionsketch_cli"]
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and "import" in node.value and "motionsketch_cli" in node.value):
            try:
                inner = ast.parse(node.value)
            except SyntaxError:  # prose naming the package
                continue
            out += [(node.lineno, module, name) for _, module, name in _imports(inner)]
    return out


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_package_name_the_script_imports_exists(name):
    path = SCRIPTS_DIR / f"{name}.py"
    missing = []
    for line, module, attribute in _imports(ast.parse(path.read_text(), str(path))):
        try:
            imported = importlib.import_module(module)
        except ImportError as exc:
            missing.append(f"{path.name}:{line}: {module} ({exc})")
            continue
        if attribute is not None and not hasattr(imported, attribute):
            missing.append(f"{path.name}:{line}: {module}.{attribute}")
    assert not missing, "\n".join(missing)


def test_bench_sweep_passes_flags_the_sweep_command_has():
    import typer

    from motionsketch_cli.cli.app import app

    sweep = typer.main.get_command(app).commands["sweep"]
    flags = {opt for param in sweep.params for opt in param.opts}
    used = {a for a in script("bench_sweep").sweep_args(Path("out"), [1.0], [10])
            if a.startswith("-") and a not in ("-m",)}
    assert used | {"--serial", "--workers", "--resume"} <= flags


@pytest.mark.parametrize("problem", ["brockett", "two_link_benchmark", "cart_pole"])
def test_peers_reads_the_sketch_and_the_geometry_of_a_problem(problem):
    """The peers' initial guess differentiates the sketch exactly: its expressions read again
    from the file give the problem's own sketch (fields given; none, the projector form; a
    mechanical system's default sketch)."""
    from motionsketch_cli import load_problem

    peers = script("peers")
    p = load_problem(PROBLEMS / f"{problem}.yaml")
    t = np.linspace(0.0, 1.0, 7)
    values, rates = peers._sketch_on(peers.sketch_expressions(p), t)
    np.testing.assert_allclose(values, p.sketch(t), rtol=0, atol=1e-14)
    assert rates.shape == values.shape
    if not p.drifting:  # the peer's fields (a mechanical system's take seconds of sympy)
        assert len(peers._geometry(p).x) == p.n


def test_the_peers_build_their_nlps():
    pytest.importorskip("casadi")
    from motionsketch_cli import load_problem

    peers, peers_drift = script("peers"), script("peers_drift")
    problem = load_problem(PROBLEMS / "unicycle_obstacle.yaml")
    for method in peers.METHODS:
        nlp = peers.build_nlp(problem, 10, method)
        assert nlp["z0"].shape == (problem.n * 10 + nlp["p"] * nlp["M"],)
    nlp = peers_drift.build_nlp("double_integrator", 10)
    assert nlp["z0"].shape == (2 * 10 + 9,)


@pytest.mark.slow
@pytest.mark.parametrize("name", SCRIPTS)
def test_the_script_runs_with_its_smallest_arguments(name, tmp_path):
    if name in CASADI:
        pytest.importorskip("casadi")
    if name in HEAVY and os.environ.get("MSKETCH_SCRIPTS") != "all":
        pytest.skip("a minute's run: MSKETCH_SCRIPTS=all runs it")
    args = [a.replace("{tmp}", str(tmp_path)) for a in QUICK[name]]
    done = subprocess.run([sys.executable, str(SCRIPTS_DIR / f"{name}.py"), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    if name == "arm_chain":
        assert (tmp_path / "arm_chain_2.urdf").is_file()
    elif name == "reference_numbers":
        assert (tmp_path / "numbers.json").is_file()
    elif name != "bench_sweep":
        # a markdown table: its header, its rule and at least one row
        rows = [line for line in done.stdout.splitlines() if line.startswith("|")]
        assert len(rows) >= 3, done.stdout
        assert "| failed |" not in done.stdout, done.stdout  # bench_scale: a child crashed


def test_the_dynamics_peer_is_pinocchios_forward_dynamics():
    # the RNEA the CasADi peer builds from a model's placements and inertias, against aba
    pytest.importorskip("casadi")
    pytest.importorskip("example_robot_data")
    import casadi as ca

    peers_dynamics = script("peers_dynamics")
    for name in ("double_pendulum", "ur5"):
        model = peers_dynamics.load_model(name=name)
        assert peers_dynamics.check(model, peers_dynamics.forward(ca, model)) < 1e-10, name
