"""The ``anklerehab`` command line: the main group, the JSON and error contract of every command.
The commands live in ``anklerehab.commands``, one module per command group.

Stdout carries results (one JSON object with ``--json``); progress and notices go through
``logging`` (each module's ``logging.getLogger(__name__)``) to stderr, configured here once:
notices by default, only warnings with ``--quiet``, debug lines too with ``--verbose``."""
from __future__ import annotations

import importlib
import logging
import sys
from typing import Sequence

import click

from anklerehab.output import emit_json  # noqa: F401  (re-exported: the commands' JSON contract)

from anklecore import __version__
from anklecore.errors import AnkleRehabError

# One module per command group; each adds its commands with ``register(main_group)``.
COMMAND_MODULES = ("model", "attachments", "plan", "sensitivity", "robot", "execute", "assess", "calibrate",
                   "validate", "run", "signing", "studio")
#: the top-level commands each module registers (tests/test_cli_lazy.py checks it against ``register``):
#: a command imports only its own module, not the others' dependencies (pandas, dask, exudyn, ...)
COMMANDS_OF_MODULE = {"model": ("model", "lengths", "wrench", "passive", "simulate"), "attachments": ("attachments",),
                      "plan": ("plan", "export"), "sensitivity": ("sensitivity",), "robot": ("robot",),
                      "execute": ("execute",), "assess": ("assess",), "calibrate": ("calibrate",),
                      "validate": ("validate",), "run": ("run",), "signing": ("key", "sign", "verify"),
                      "studio": ("studio",)}


#: the loggers of our packages, whose level -v/-q set (third-party loggers stay at warnings)
LIBRARY_LOGGERS = ("anklecore", "anklerehab", "plans", "geometry", "biomech", "optimize", "robot_interface")


class _StderrHandler(logging.StreamHandler):
    """Writes to the current ``sys.stderr`` (click's CliRunner swaps it per invocation)."""

    def __init__(self) -> None:
        super().__init__()

    @property  # type: ignore[override]
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"anklerehab: warning: {msg}"
        if record.levelno < logging.INFO:
            return f"anklerehab: debug: {record.name}: {msg}"
        return f"anklerehab: {msg}"


def configure_logging(verbosity: int = 0) -> None:
    """One stderr handler on the root logger (added once per process); ``verbosity`` -1 quiet
    (warnings), 0 notices, 1 debug, for our packages' loggers."""
    root = logging.getLogger()
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        handler = _StderrHandler()
        handler.setFormatter(_Formatter())
        root.addHandler(handler)
    level = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}[max(-1, min(1, verbosity))]
    for name in LIBRARY_LOGGERS:
        logging.getLogger(name).setLevel(level)


class LazyGroup(click.Group):
    """A group whose commands' modules are imported when a command is looked up by name
    (``COMMANDS_OF_MODULE``); listing them (``--help``) or reading ``commands`` imports them all."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._loaded: set[str] = set()

    @property
    def commands(self) -> dict:  # type: ignore[override]
        for module in COMMAND_MODULES:
            self._load(module)
        return self._commands

    @commands.setter
    def commands(self, value) -> None:
        self._commands = dict(value)

    def add_command(self, cmd, name=None) -> None:
        name = name or cmd.name
        click.core._check_nested_chain(self, name, cmd, register=True)  # what click.Group.add_command checks
        self._commands[name] = cmd

    def _load(self, module: str) -> None:
        if module not in self._loaded:
            self._loaded.add(module)
            importlib.import_module(f"anklerehab.commands.{module}").register(self)

    def get_command(self, ctx, cmd_name):
        for module, names in COMMANDS_OF_MODULE.items():
            if cmd_name in names:
                self._load(module)
        return self._commands.get(cmd_name)

    def list_commands(self, ctx):
        return sorted(self.commands)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="anklerehab")
@click.option("-v", "--verbose", is_flag=True, help="Also debug messages on stderr (files read, cache hits).")
@click.option("-q", "--quiet", is_flag=True, help="No progress or notices on stderr, only warnings and errors.")
def main_group(verbose: bool, quiet: bool) -> None:
    """Safe, optimal ankle rehabilitation trajectories from a biomechanical ankle-foot model.

    Angles on the command line are in degrees; everything inside is SI with radians.
    """
    if verbose and quiet:
        raise click.UsageError("--verbose and --quiet exclude each other")
    configure_logging(1 if verbose else -1 if quiet else 0)


def _register_all() -> None:
    """Import every command module now (``main_group.commands`` does the same on first use)."""
    main_group.commands  # noqa: B018


def one_line(text: str) -> str:
    """An error message as one line (a multi-line message joined with '; ')."""
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


def fail(message: str) -> None:
    """The error contract: one line ``error: ...`` on stderr, exit status 2."""
    click.echo(f"error: {one_line(message)}", err=True)
    sys.exit(2)


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry: bad input gives one clear line on stderr and exit status 2
    (``error: ...``; a usage error too, without click's usage block: ``--help`` shows that)."""
    try:
        main_group.main(args=argv, prog_name="anklerehab", standalone_mode=False)
    except AnkleRehabError as exc:
        fail(str(exc))
    except UnicodeDecodeError as exc:  # a reader that did not name its file (read_text does)
        fail(f"an input file is not UTF-8 text (byte {exc.start}: {exc.reason})")
    except OSError as exc:  # an output path that cannot be created or written (no traceback for a user)
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        fail(f"{where}{exc.strerror or exc}")
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(1)
    except click.exceptions.NoArgsIsHelpError as exc:  # a group without its command: the help
        exc.show()
        sys.exit(2)
    except click.ClickException as exc:
        fail(exc.format_message())
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)


if __name__ == "__main__":
    # the commands import anklerehab.cli; run that module's group, not this __main__ copy of it
    from anklerehab.cli import main as _main

    _main()
