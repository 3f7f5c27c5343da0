"""``--knee``, ``--model`` and ``--attachments``: how every command that uses the ankle-foot model builds it.

``@model_options`` adds the three options (keyword arguments ``knee_deg`` and ``model_file``;
``--attachments FILE`` is kept in the click context, ``attachments_from_context``, so that no
command's signature has to carry it); ``model_from_options`` builds the model from them, the same
way for every command: ``biomech.model.build_default_model`` with the attachment file's points and
the model file's values (``load_model_file``) on top, an explicit ``--knee`` winning over the file's
``knee_deg``. ``model_provenance`` is what a plan or report records about the model used.
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

import click

from anklecore.errors import AnkleRehabError

#: --knee's allowed range (deg of flexion, 0 = extended); the same as a model file's knee_deg
KNEE_RANGE_DEG = (0.0, 120.0)


def check_knee(knee_deg: float | None) -> float | None:
    """``--knee`` as a float in KNEE_RANGE_DEG (None: not given)."""
    if knee_deg is None:
        return None
    lo, hi = KNEE_RANGE_DEG
    if not (math.isfinite(knee_deg) and lo <= knee_deg <= hi):
        raise AnkleRehabError(f"--knee = {knee_deg:g}: allowed {lo:g}..{hi:g} deg")
    return float(knee_deg)


#: where ``--attachments`` is kept in the click context (``click.Context.meta``)
ATTACHMENTS_META_KEY = "anklerehab.attachments_file"


def _remember_attachments(ctx: click.Context, _param, value):
    if value is not None:
        from geometry.attachments import load_attachments

        load_attachments(value)  # refused here, before any work, if unreadable or invalid
    ctx.meta[ATTACHMENTS_META_KEY] = value
    return value


def attachments_from_context() -> Path | None:
    """The ``--attachments`` file of the command being run (None: not given, or outside a command)."""
    ctx = click.get_current_context(silent=True)
    return None if ctx is None else ctx.meta.get(ATTACHMENTS_META_KEY)


def model_options(func):
    """Add ``--knee DEG`` (-> ``knee_deg``), ``--model FILE`` (-> ``model_file``) and
    ``--attachments FILE`` (-> ``attachments_from_context()``) to a command."""
    func = click.option("--attachments", "attachments_file", type=click.Path(dir_okay=False, path_type=Path),
                        default=None, expose_value=False, callback=_remember_attachments, is_eager=False,
                        help="Attachment file (YAML, 'anklerehab attachments' / 'anklerehab studio') whose "
                             "ligament and muscle points replace data/attachments.yaml's.")(func)
    func = click.option("--model", "model_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
                        help="Model file (YAML) with values replacing the default model's "
                             "(keys: 'anklerehab model info --json'), or a subject's OpenSim model (.osim), "
                             "imported on the fly as 'anklerehab model import' does.")(func)
    func = click.option("--knee", "knee_deg", type=float, default=None,
                        help="Knee flexion in degrees (0 = extended, allowed 0..120); the gastrocnemius "
                             "crosses the knee. Default: the model file's knee_deg, else data/model.yaml's "
                             "(90, seated in the robot).")(func)
    return func


def load_overrides(model_file, side: str = "right", knee_deg: float | None = None):
    """The values a model file sets (``biomech.model.load_model_file``), or None without a file. A
    ``.osim`` file is imported first (biomech.opensim_import.cached_import, at ``side`` and
    ``knee_deg``, None: data/model.yaml's knee angle)."""
    if model_file is None:
        return None
    from biomech.model import load_model_file

    if Path(model_file).suffix.lower() == ".osim":
        from biomech.opensim_import import cached_import

        model_file = cached_import(model_file, side, check_knee(knee_deg))
    return load_model_file(model_file)


def model_from_options(side: str = "right", knee_deg: float | None = None, model_file=None, **kwargs):
    """The model a command runs on: the default model at ``knee_deg`` (None: the file's, else the
    default's) with the ``--attachments`` file's points and ``model_file``'s values; ``kwargs`` go to
    ``build_default_model`` (e.g. ``gravity_G``, ``attachments_file`` to override the context's).
    A subject's ``.osim`` is imported at ``knee_deg`` (see load_overrides)."""
    from biomech.model import build_default_model

    kwargs.setdefault("attachments_file", attachments_from_context())
    overrides = load_overrides(model_file, side, knee_deg)
    if model_file is not None and Path(model_file).suffix.lower() == ".osim":
        knee_deg = None  # imported at that knee angle: the model file carries it
    return build_default_model(side, knee_angle_deg=check_knee(knee_deg), overrides=overrides, **kwargs)


def file_sha256(path) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        raise AnkleRehabError(f"--model = {str(path)!r}: cannot read the model file: {exc.strerror or exc}") from None


def model_provenance(model, model_file=None) -> dict:
    """What a plan records about its model besides its data hash (``AnkleModel.data_hash``, the plan's
    ``provenance.model_data_sha256``): the knee angle, the model file (path, SHA-256 of its content)
    and, with ``--attachments``, the attachment file (likewise)."""
    out = {"knee_deg": float(model.param("knee_deg")),
           "file": None if model_file is None else str(model_file),
           "file_sha256": None if model_file is None else file_sha256(model_file)}
    attachments = attachments_from_context()
    if attachments is not None:  # only with --attachments: older records keep their form
        out |= {"attachments_file": str(attachments), "attachments_file_sha256": file_sha256(attachments)}
    return out
