"""The Sphinx site builds from the docstrings with warnings as errors (what ``make docs`` runs), and
holds what its pages promise: every module of every package in the API reference, every command
in the CLI page, each tutorial script on its page."""
import importlib
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("anklecore", "geometry", "biomech", "plans", "optimize", "robot_interface", "anklerehab")


def all_modules():
    names = []
    for pkg in PACKAGES:
        names.append(pkg)
        module = importlib.import_module(pkg)
        # __main__ is the `python -m` entry point, not API
        names += [m.name for m in pkgutil.walk_packages(module.__path__, pkg + ".") if not m.name.endswith(".__main__")]
    return names


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    out = tmp_path / "html"
    check_site(build(out))


def build(out):
    env = dict(os.environ, MPLBACKEND="Agg")
    # toc_object_entries off: furo copies the whole navigation tree into every page, and with every
    # documented function in it that is a third of the build; it changes no warning and no page
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-D", "toc_object_entries=0",
                           "-b", "html", str(ROOT / "docs"), str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-5000:]
    assert "WARNING" not in proc.stderr and "ERROR" not in proc.stderr, proc.stderr[-5000:]
    return out


def check_site(out):
    generated = out / "api" / "generated"
    missing = [m for m in all_modules() if not (generated / f"{m}.html").is_file()]
    assert not missing, f"modules without an API page: {missing}"
    # documented members, not just module titles: the functions the tutorials call
    plan_page = (generated / "anklerehab.commands.plan.html").read_text()
    assert 'id="anklerehab.commands.plan.run_plan"' in plan_page
    sens_page = (generated / "optimize.sensitivity.html").read_text()
    assert 'id="optimize.sensitivity.monte_carlo"' in sens_page

    import click

    from anklerehab.cli import main_group
    cli_page = (out / "cli.html").read_text()

    def commands(group, prefix):
        for name, cmd in group.commands.items():
            yield f"{prefix}-{name}"
            if isinstance(cmd, click.Group):
                yield from commands(cmd, f"{prefix}-{name}")

    for anchor in commands(main_group, "anklerehab"):
        assert f'id="{anchor}"' in cli_page, f"command {anchor} is not on the CLI page"

    for script in ("plan_an_exercise", "sensitivity_study", "export_and_execute"):
        page = re.sub(r"<[^>]+>", "", (out / "tutorials" / f"{script}.html").read_text())
        source = (ROOT / "examples" / "tutorials" / f"{script}.py").read_text()
        # the page shows the script as it is (its last statement, HTML-escaped quotes aside)
        last = [ln for ln in source.splitlines() if ln.strip()][-1].strip()
        assert last.replace('"', "&quot;").replace("'", "&#39;") in page or last in page, (script, last)
