"""``anklerehab studio``: the model, its attachments and its plans in the browser (anklerehab.studio)."""
from __future__ import annotations

import logging
import time
from pathlib import Path

import click

from anklecore.errors import AnkleRehabError
from anklerehab.commands.checks import Count
from anklerehab.commands.model_options import attachments_from_context, model_options

log = logging.getLogger(__name__)


@click.command("studio")
@model_options
@click.option("--side", type=click.Choice(["right", "left"]), default="right", show_default=True, help="Which foot.")
@click.option("--plan", "plan_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="An exercise plan (JSON) to show in the Plan tab.")
@click.option("--execution", "execution_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="An execution folder ('anklerehab execute --sim --out DIR') to replay against --plan.")
@click.option("--save-to", "save_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Attachment file that Save writes (default: the --attachments file).")
@click.option("--port", type=Count(0, 65535), default=0, show_default=True,
              help="Port on 127.0.0.1 (0: a free one).")
@click.option("--no-browser", is_flag=True, help="Do not open a browser; only print the URL.")
@click.option("--serve-seconds", type=Count(1, 10 ** 7), default=None, hidden=True,
              help="Stop after this many seconds (tests, demos); default: until Ctrl-C.")
def studio_command(knee_deg, model_file, side, plan_file, execution_dir, save_file, port, no_browser, serve_seconds):
    """A local web application: the model in 3D with live numbers, attachment editing with curves and
    checks, and plans animated (served on 127.0.0.1 only; the printed URL carries a one-time token,
    requests without it are refused)."""
    attachments = attachments_from_context()
    if execution_dir is not None and plan_file is None:
        raise AnkleRehabError("--execution needs --plan (the plan that was executed)")
    if plan_file is not None:
        from plans.format import load_plan

        load_plan(plan_file)  # refused before the server starts
    if execution_dir is not None and not (Path(execution_dir) / "log.npz").is_file():
        raise AnkleRehabError(f"--execution = {str(execution_dir)!r}: no log.npz there (not an "
                              "'anklerehab execute --out' folder)")
    if save_file is not None:
        from anklecore.io import check_output_file
        from geometry.attachments import is_package_data

        if is_package_data(save_file):
            raise AnkleRehabError(f"--save-to = {str(save_file)!r}: the package's own data (read-only)")
        check_output_file(save_file, "attachment file (--save-to)")
    try:
        import viser  # noqa: F401
    except ImportError:
        raise AnkleRehabError("studio: the viser package is missing; install the studio extra: "
                              "pip install 'anklerehab[studio]'") from None
    from anklerehab.studio.app import Studio
    from anklerehab.studio.session import StudioSession

    session = StudioSession(side=side, knee_deg=knee_deg, model_file=None if model_file is None else str(model_file),
                            attachments_file=None if attachments is None else str(attachments))
    studio = Studio(session, plan_file=plan_file, execution_dir=execution_dir, save_file=save_file, port=port).start()
    click.echo(f"anklerehab studio: {studio.url}", nl=True)
    click.echo("(served on 127.0.0.1 only; the token in the URL is needed; Ctrl-C stops)", err=True)
    if not no_browser:
        import webbrowser

        webbrowser.open(studio.url)
    try:
        end = None if serve_seconds is None else time.monotonic() + serve_seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        studio.stop()


def register(group) -> None:
    group.add_command(studio_command)
