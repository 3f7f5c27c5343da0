"""The package as installed: data files through anklecore.resources, file modes of written files,
logging on stderr, the compiler fallback, py.typed, the version a plan records, and a built wheel
that runs from outside the repository."""
import importlib.metadata
import json
import logging
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner

import anklecore
from anklecore import compiled as C
from anklecore.io import write_text_atomic
from anklecore.resources import data_dir, data_files, data_path

ROOT = Path(__file__).resolve().parent.parent
LIBRARY_PACKAGES = ("anklecore", "plans", "geometry", "biomech", "optimize", "robot_interface", "anklerehab")


# ---- data files ------------------------------------------------------------------------------

def test_default_data_files_come_from_the_accessor():
    from biomech.model import MODEL_DATA_FILE
    from geometry.attachments import DEFAULT_PATH
    from robot_interface.actuators import DEFAULT_DATA_PATH
    from robot_interface.platform import DEFAULT_PLATFORM_FILE

    assert MODEL_DATA_FILE == data_path("model.yaml") and DEFAULT_PATH == data_path("attachments.yaml")
    assert DEFAULT_PLATFORM_FILE == data_path("platform.yaml") and DEFAULT_DATA_PATH == data_path("actuators.yaml")
    names = {p.name for p in data_files("**/*.yaml")}
    assert {"model.yaml", "attachments.yaml", "platform.yaml", "actuators.yaml"} <= names
    # the editable install maps anklecore.data onto the repository's data/ folder
    assert data_dir().resolve() == (ROOT / "data").resolve()


def test_pyproject_lists_every_package_of_the_tree():
    tomllib = pytest.importorskip("tomllib")
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in LIBRARY_PACKAGES
             for p in (ROOT / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert found | {"anklecore.data"} == listed
    assert cfg["package-dir"] == {"anklecore.data": "data"}
    for top in LIBRARY_PACKAGES:
        assert (ROOT / top / "py.typed").is_file(), top


# ---- file modes ------------------------------------------------------------------------------

@pytest.fixture
def umask():
    old = os.umask(0o022)
    yield os.umask
    os.umask(old)


def _mode(p):
    return stat.S_IMODE(p.stat().st_mode)


def test_new_files_get_the_umask_and_replaced_ones_keep_their_mode(tmp_path, umask):
    write_text_atomic(tmp_path / "a.txt", "x")
    assert _mode(tmp_path / "a.txt") == 0o644
    umask(0o077)
    write_text_atomic(tmp_path / "b.txt", "x")
    assert _mode(tmp_path / "b.txt") == 0o600
    (tmp_path / "a.txt").chmod(0o640)
    write_text_atomic(tmp_path / "a.txt", "y")
    assert _mode(tmp_path / "a.txt") == 0o640 and (tmp_path / "a.txt").read_text() == "y"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_attachments_set_keeps_the_file_mode(tmp_path, umask):
    from anklerehab.cli import main_group
    from geometry.attachments import load_attachments

    f = tmp_path / "att.yaml"
    load_attachments().save(f)
    assert _mode(f) == 0o644
    f.chmod(0o664)
    before = f.read_bytes()
    pos = load_attachments(f).element("CFL").points[1].position_m * 1e3 + np.array([0.0, 0.0, 3.0])
    r = CliRunner().invoke(main_group, ["attachments", "set", "CFL", "--point", "1", "--bone", "foot", "--position",
                                        ",".join(f"{x:.4f}" for x in pos), "--units", "mm", "--snap", "--file", str(f)])
    assert r.exit_code == 0, r.output
    assert f.read_bytes() != before and _mode(f) == 0o664


# ---- logging ---------------------------------------------------------------------------------

def test_cli_debug_lines_only_with_verbose_and_json_stays_one_object():
    from anklerehab.cli import main_group

    runner = CliRunner()
    plain = runner.invoke(main_group, ["attachments", "list", "--json"])
    verbose = runner.invoke(main_group, ["-v", "attachments", "list", "--json"])
    assert plain.exit_code == verbose.exit_code == 0
    assert "debug" not in plain.stderr
    assert f"anklerehab: debug: anklecore.io: reading attachment file {data_path('attachments.yaml')}" in verbose.stderr
    for r in (plain, verbose):
        assert len(json.loads(r.stdout)["elements"]) > 11    # the whole of stdout is one JSON object
    assert runner.invoke(main_group, ["-v", "-q", "model", "info"]).exit_code == 2


def test_cli_notices_by_default_not_with_quiet(monkeypatch):
    """A notice logged during a command (here the compiler fallback's, the first in the process)."""
    from anklerehab.cli import main_group

    monkeypatch.setattr(C, "COMPILER", "no-such-cc-anklerehab")
    monkeypatch.delenv(C.CC_ENV, raising=False)
    commands_model = importlib.import_module("anklerehab.commands.model")
    real_summary = commands_model.model_summary
    x = ca.SX.sym("x")

    def summary(model, *args):  # model info with a compiled function inside
        C.compiled_function(ca.Function("notice_probe", [x], [2 * x]))
        return real_summary(model, *args)

    monkeypatch.setattr(commands_model, "model_summary", summary)
    runs = {}
    for flag in ("", "--quiet"):
        monkeypatch.setattr(C, "_fallback_noted", False)
        runs[flag] = CliRunner().invoke(main_group, [flag, "model", "info", "--json"] if flag else ["model", "info", "--json"])
    default, quiet = runs[""], runs["--quiet"]
    assert default.exit_code == quiet.exit_code == 0
    assert "anklerehab: no working C compiler (notice_probe: no-such-cc-anklerehab not found" in default.stderr
    assert quiet.stderr == ""
    assert json.loads(default.stdout) == json.loads(quiet.stdout)


# ---- compiler fallback -----------------------------------------------------------------------

def _fn():
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    return ca.Function("fallback_probe", [x, p], [ca.sin(x) * p[0] + p[1], ca.sumsqr(x) * p[1]], ["x", "p"], ["y", "s"])


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_without_a_compiler_results_equal_the_compiled_ones(tmp_path, monkeypatch, caplog):
    f = _fn()
    compiled = C.compiled_function(f, derivatives="all", cache_dir=tmp_path / "gcc")
    assert compiled.class_name() == "External"
    monkeypatch.setenv(C.CC_ENV, str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(C, "_fallback_noted", False)
    with caplog.at_level(logging.DEBUG, logger="anklecore.compiled"):
        plain = C.compiled_function(f, derivatives="all", cache_dir=tmp_path / "none")
        again = C.compiled_function(f, cache_dir=tmp_path / "none")
    assert plain is f and again is f and not (tmp_path / "none").exists()
    notices = [r for r in caplog.records if r.levelno == logging.INFO]
    assert len(notices) == 1 and "no-such-compiler not found" in notices[0].getMessage()  # once per process
    x, p = [0.3, -0.2, 1.1], [1.5, -0.4]
    for a, b in zip(compiled(x, p), plain(x, p)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14, atol=1e-15)
    jc, jp = compiled.jacobian(), plain.jacobian()
    for a, b in zip(jc(x, p, *compiled(x, p)), jp(x, p, *plain(x, p))):
        np.testing.assert_allclose(np.asarray(ca.DM(a)), np.asarray(ca.DM(b)), rtol=1e-13, atol=1e-14)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_cli_execute_without_a_compiler_matches_the_compiled_run(tmp_path, cli_plan):
    """The simulated robot compiles the plant and foot forces; with $ANKLEREHAB_CC pointing at
    nothing the same command runs through casadi, says so once, and gives the same summary."""
    plan = cli_plan("2,1", duration="0.3")     # short: the casadi-only plant runs several times slower
    runs = {}
    for name, cc in (("gcc", "gcc"), ("none", str(tmp_path / "no-such-cc"))):
        env = dict(os.environ, ANKLEREHAB_CC=cc, MPLBACKEND="Agg")
        r = subprocess.run([sys.executable, "-m", "anklerehab", "execute", str(plan), "--sim", "--json", "--allow-unsigned",
                            "--out", str(tmp_path / name)], capture_output=True, text=True, env=env, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        runs[name] = (json.loads(r.stdout), r.stderr)
    assert "no working C compiler" not in runs["gcc"][1]
    assert runs["none"][1].count("no working C compiler") == 1
    a, b = runs["gcc"][0], runs["none"][0]
    assert a.keys() == b.keys() and a["samples"] == b["samples"] > 0
    for key in ("rms_error_deg", "rms_error_true_deg", "peak_command_force_N", "peak_ligament_tension_N", "envelope"):
        np.testing.assert_allclose(_numbers(a[key]), _numbers(b[key]), rtol=1e-6, atol=1e-9)
    log_a, log_b = np.load(tmp_path / "gcc" / a["log"]), np.load(tmp_path / "none" / b["log"])
    assert set(log_a.files) == set(log_b.files)
    for k in log_a.files:
        if log_a[k].dtype.kind == "f":
            np.testing.assert_allclose(log_a[k], log_b[k], rtol=1e-6, atol=1e-9, err_msg=k)


def _numbers(v):
    if isinstance(v, dict):
        return [x for k in sorted(v) for x in _numbers(v[k])]
    if isinstance(v, list):
        return [x for e in v for x in _numbers(e)]
    return [float(v)]


# ---- version ---------------------------------------------------------------------------------

def test_version_from_the_installed_metadata_and_recorded_in_plans(cli_plan):
    from plans.format import load_plan

    assert anklecore.__version__ == importlib.metadata.version("anklerehab") != "0.0.0+source"
    plan = load_plan(cli_plan("6,3"))
    assert plan["provenance"]["package_version"] == anklecore.__version__


# ---- the wheel -------------------------------------------------------------------------------

@pytest.mark.slow
def test_wheel_carries_the_data_and_runs_outside_the_repository(tmp_path):
    """Build the wheel from a copy of the tree, install it into a folder, and run a command that
    reads data/ files and a bone mesh from a folder outside the repository."""
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "build", "dist", "results", "out",
                                                           "*.egg-info", "__pycache__", ".pytest_cache"))
    wheels, target, work = tmp_path / "wheels", tmp_path / "target", tmp_path / "work"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    r = subprocess.run([*pip, "wheel", "--no-deps", "-w", str(wheels), str(src)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = wheels.glob("anklerehab-*.whl")
    r = subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("model.yaml", "attachments.yaml", "platform.yaml", "actuators.yaml", "README.md"):
        assert (target / "anklecore" / "data" / name).read_bytes() == (ROOT / "data" / name).read_bytes()
    assert all((target / p / "py.typed").is_file() for p in LIBRARY_PACKAGES)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    env.update(PYTHONPATH=str(target), MPLBACKEND="Agg")
    probe = ("import anklecore.resources as r, biomech.model as m; "
             "print(r.data_path('model.yaml')); print(m.MODEL_DATA_FILE)")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=work)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(target / "anklecore" / "data" / "model.yaml")] * 2
    # model info reads model.yaml and attachments.yaml and measures the ligaments on the myo-sim meshes
    # (built afresh: a model from the on-disk cache reads no data file)
    r = subprocess.run([sys.executable, "-m", "anklerehab.cli", "-v", "model", "info", "--json"],
                       capture_output=True, text=True, env={**env, "ANKLEREHAB_OBJECT_CACHE": "0"}, cwd=work)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert len(info["ligaments"]) == 11 and info["side"] == "right"
    read = [line.rsplit(" ", 1)[1] for line in r.stderr.splitlines() if "anklecore.io: reading" in line]
    assert read and all(p.startswith(str(target)) for p in read), r.stderr


def test_unreadable_inputs_and_outputs_are_one_error_line(tmp_path):
    """A model file that is not UTF-8 and an output folder that cannot be created end in one
    ``error:`` line and exit 2, not a traceback."""
    import subprocess
    import sys

    bad = tmp_path / "binary.yaml"
    bad.write_bytes(b"\xff\xfe\x00garbage")
    for args, expected in ((["lengths", "--ankle", "0", "--subtalar", "0", "--model", str(bad)], "not UTF-8 text"),
                           (["validate", "--out", "/proc/anklerehab-test", "--no-plots"], "/proc/anklerehab-test")):
        p = subprocess.run([sys.executable, "-m", "anklerehab", *args], capture_output=True, text=True, timeout=600)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], p.stderr
