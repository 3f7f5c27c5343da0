"""The checks of one element, as the studio shows them: what ``anklerehab attachments validate``
checks of its points (on the bone surface, ligament length at neutral; geometry.attachments) and the
published measurements of ``anklerehab validate`` that name it (biomech.validation), each pass/fail."""
from __future__ import annotations

import functools

from geometry.attachments import LIGAMENT_LENGTH_RANGE_M, OFF_SURFACE_TOL_M, VIA_POINT_MAX_DISTANCE_M


@functools.lru_cache(maxsize=1)
def _references():
    from biomech.validation import load_references

    return load_references()[1]


def element_checks(session, name: str) -> list[dict]:
    """[{name, model, reference, ok}] for element ``name`` of the session's current attachments/model."""
    from biomech import validation
    from biomech.model import model_with_attachments

    s = session
    e = s.attachments.element(name)
    rows = []
    dists = s.attachments.surface_distances(s.anatomy)[name]
    for j, d in enumerate(dists):
        if d != d:  # a myo-sim site: not checked (as attachments validate)
            continue
        via = e.kind == "muscle" and 0 < j < len(e.points) - 1
        tol = VIA_POINT_MAX_DISTANCE_M if via else OFF_SURFACE_TOL_M
        rows.append({"name": f"point {j} on the {e.points[j].bone} surface", "model": f"{d * 1e3:.2f} mm",
                     "reference": f"<= {tol * 1e3:g} mm", "ok": d <= tol})
    if e.kind == "ligament":
        L0 = s.attachments.neutral_length(e, s.anatomy)
        lo, hi = LIGAMENT_LENGTH_RANGE_M
        rows.append({"name": "neutral length plausible", "model": f"{L0 * 1e3:.1f} mm",
                     "reference": f"{lo * 1e3:g}-{hi * 1e3:g} mm", "ok": lo <= L0 <= hi})
    models = {float(s.knee_deg_used): s.model}

    def model_for_knee(knee):
        knee = float(knee)
        if knee not in models:
            models[knee] = model_with_attachments(s.attachments, s.side, knee, overrides=s.overrides)
        return models[knee]

    ev = validation._Evaluator(model_for_knee, float(s.knee_deg_used))
    for check in _references():
        if check.spec.get("ligament") != name:
            continue
        value, _detail = ev.evaluate(check)
        ok = validation.agrees(value, check.reference, check.spread, check.spread_kind)
        rows.append({"name": f"{check.name} ({check.source.key})",
                     "model": "n/a" if value is None else f"{value:.3g} {check.unit}",
                     "reference": f"{check.reference} {check.unit} ({check.spread_kind} {check.spread})", "ok": bool(ok)})
    return rows
