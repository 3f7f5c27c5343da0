"""``anklerehab validate``: the model against published measurements (data/validation/, see
:mod:`biomech.validation` for the checks and the definition of agreement)."""
from __future__ import annotations

import functools
from pathlib import Path

import click

from anklecore.errors import AnkleRehabError
from anklerehab.commands.model_options import attachments_from_context, check_knee, load_overrides, model_options


@click.command("validate")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder (validation.json, validation.md, PNG plots).")
@click.option("--references", "references", type=click.Path(file_okay=False), default=None,
              help="Folder of reference files (default data/validation).")
@click.option("--no-plots", is_flag=True, help="Skip the PNG figures.")
@model_options
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
def validate_command(out_dir, references, no_plots, knee_deg, model_file, as_json):
    """Compare the model with published measurements, each check with its citation.

    --knee is the knee angle of the checks that state none (the others use theirs); --model
    validates the model of a model file instead of the default one."""
    from anklecore.io import check_output_dir, output_folder
    from biomech import validation

    knee_deg = check_knee(knee_deg)
    check_output_dir(out_dir)
    overrides = load_overrides(model_file)
    model_for_knee = None
    attachments = attachments_from_context()
    if overrides or attachments is not None:
        if overrides and knee_deg is None and "knee_deg" in overrides:
            knee_deg = float(overrides.get("knee_deg"))
        model_for_knee = functools.partial(validation.default_model_for_knee, overrides=overrides,
                                           attachments_file=attachments)
    directory = Path(references) if references else validation.VALIDATION_DIR
    if not directory.is_dir():
        raise AnkleRehabError(f"--references = {str(directory)!r}: no such folder of reference files")
    result = validation.run_validation(directory, knee_deg=knee_deg, model_for_knee=model_for_knee,
                                       curves=not no_plots)
    result["model_file"] = None if model_file is None else str(model_file)
    with output_folder(out_dir):
        files = validation.write_report(result, out_dir, directory, plots=not no_plots)
    if as_json:
        from anklerehab.output import emit_json

        emit_json({k: v for k, v in result.items() if k != "curves"} | {"files": files})
        return
    click.echo(f"{result['passed']} of {result['total']} checks agree ({result['sources']} sources); "
               f"report in {Path(out_dir) / 'validation.md'}")
    for c in result["checks"]:
        if not c["agrees"]:
            click.echo(f"  disagrees: {c['name']} ({c['source_key']})")


def register(group) -> None:
    group.add_command(validate_command)
