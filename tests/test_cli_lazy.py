"""The CLI imports a command's module only when that command runs (anklerehab.cli.LazyGroup)."""
import subprocess
import sys

import click


def test_command_map_matches_what_each_module_registers():
    import importlib

    from anklerehab.cli import COMMAND_MODULES, COMMANDS_OF_MODULE

    assert set(COMMANDS_OF_MODULE) == set(COMMAND_MODULES)
    for module, names in COMMANDS_OF_MODULE.items():
        group = click.Group("probe")
        importlib.import_module(f"anklerehab.commands.{module}").register(group)
        assert set(group.commands) == set(names), module


def test_plan_help_imports_neither_other_commands_nor_heavy_libraries():
    code = ("import sys\nfrom anklerehab.cli import main\ntry:\n    main(['plan', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('pandas', 'dask', 'exudyn', 'matplotlib', 'anklerehab.commands.assess',"
            " 'anklerehab.commands.run', 'robot_interface.executor') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Usage:" in out.stdout and out.stdout.strip().splitlines()[-1] == "[]"


def test_every_command_is_listed_and_reachable():
    from anklerehab.cli import COMMANDS_OF_MODULE, main_group

    names = {n for ns in COMMANDS_OF_MODULE.values() for n in ns}
    ctx = click.Context(main_group)
    assert set(main_group.list_commands(ctx)) == names
    assert all(main_group.get_command(ctx, n) is not None for n in names)
    assert main_group.get_command(ctx, "no-such-command") is None
