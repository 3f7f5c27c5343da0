"""``--knee`` and ``--model``: how every command that uses the ankle-foot model builds it.

``@model_options`` adds both options (keyword arguments ``knee_deg`` and ``model_file``);
``model_from_options`` builds the model from them, the same way for every command:
``biomech.model.build_default_model`` with the model file's values (``load_model_file``) on top,
an explicit ``--knee`` winning over the file's ``knee_deg``. ``model_provenance`` is what a plan or
report records about the model used.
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


def model_options(func):
    """Add ``--knee DEG`` (-> ``knee_deg``) and ``--model FILE`` (-> ``model_file``) to a command."""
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
    default's) with ``model_file``'s values; ``kwargs`` go to ``build_default_model`` (e.g. ``gravity_G``).
    A subject's ``.osim`` is imported at ``knee_deg`` (see load_overrides)."""
    from biomech.model import build_default_model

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
    ``provenance.model_data_sha256``): the knee angle and the model file (path, SHA-256 of its content)."""
    return {"knee_deg": float(model.param("knee_deg")),
            "file": None if model_file is None else str(model_file),
            "file_sha256": None if model_file is None else file_sha256(model_file)}
