"""Test-suite settings. Generated C code is compiled without optimisation here: on a fresh machine
the compile time of the model's large functions (minutes at -O1/-O2) would dominate the suite, while
the short simulations in the tests hardly feel the slower code. Benchmarks and users keep -O1/-O2."""
import os

os.environ.setdefault("ANKLEREHAB_COMPILE_OPT", "-O0")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def model():
    """The default model (modules that need another one define their own ``model``)."""
    from biomech.model import build_default_model
    return build_default_model()


@pytest.fixture(scope="session")
def platform():
    """The default 4-link platform (modules that need another one define their own ``platform``)."""
    from robot_interface.platform import default_platform
    return default_platform()


@pytest.fixture(scope="session")
def cli_plan(tmp_path_factory):
    """``cli_plan("12,6")``: a 1 s spline plan from neutral to that target (deg), made with the CLI."""
    from anklerehab.cli import main

    def make(to: str, duration: str = "1.0"):
        path = tmp_path_factory.mktemp("plan") / "plan.json"
        main(["plan", "--from", "0,0", "--to", to, "--duration", duration, "--out", str(path)])
        return path
    return make
