"""JSON-schema checks of data files (jsonschema, draft 2020-12) with one error message naming the
file, the field, the value and the allowed range. A schema may carry a ``unit`` keyword next to a
number's bounds (jsonschema ignores it; the message uses it). Before the schema, every number is
checked to be finite (NaN, Infinity, 1e400 read as inf, or an integer beyond the float range such as
10**400), which JSON Schema cannot express."""
from __future__ import annotations

import dataclasses
import functools
import json
import math
from typing import Any, Callable, Mapping, Sequence

from anklecore.errors import DataFileError

Path_ = tuple  # a field's path: keys and list indices from the document's root


def first_non_finite(data: Any) -> tuple[Path_, Any] | None:
    """(path, value) of the first number in the data that is not a finite float, or None."""
    stack: list[tuple[Path_, Any]] = [((), data)]
    while stack:
        where, v = stack.pop()
        if isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        if isinstance(v, float):
            if not math.isfinite(v):
                return where, v
        elif isinstance(v, int):
            if abs(v) > 1e308:
                return where, v
        elif isinstance(v, Mapping):
            stack.extend((where + (k,), w) for k, w in reversed(list(v.items())))
        elif isinstance(v, (list, tuple)):
            stack.extend((where + (i,), w) for i, w in reversed(list(enumerate(v))))
    return None


def show(value: Any, width: int = 80) -> str:
    """A value as a message shows it: huge integers by their size, long values cut."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:
        digits = str(abs(value))
        return f"{'-' if value < 0 else ''}{digits[:6]}... ({len(digits)} digits)"
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        text = f"<{type(value).__name__}>"
    return text if len(text) <= width else text[: width - 3] + "..."


def slash_path(path: Sequence) -> str:
    return "/".join(str(p) for p in path) or "(top level)"


def _range(schema: Mapping) -> str | None:
    lo_x, hi_x = "exclusiveMinimum" in schema, "exclusiveMaximum" in schema
    lo = schema.get("exclusiveMinimum", schema.get("minimum"))
    hi = schema.get("exclusiveMaximum", schema.get("maximum"))
    if lo is None and hi is None:
        return None
    unit = f" {schema['unit']}" if schema.get("unit") else ""
    return (f"{'(' if lo_x or lo is None else '['}{'-inf' if lo is None else f'{lo:g}'}, "
            f"{'inf' if hi is None else f'{hi:g}'}{')' if hi_x or hi is None else ']'}{unit}")


_TYPE_WORDS = {"number": "a number", "integer": "an integer", "string": "a string", "object": "a mapping",
               "array": "a list", "boolean": "true or false", "null": "nothing"}


def _expected(schema: Mapping) -> str:
    t = schema.get("type")
    if t is None:
        return "another value"
    words = [_TYPE_WORDS.get(x, x) for x in ([t] if isinstance(t, str) else t)]
    rng = _range(schema)
    return " or ".join(words) + (f" in {rng}" if rng else "")


@functools.lru_cache(maxsize=32)
def _validator(schema_json: str):
    # the schemas are the package's own, checked against the metaschema by tests/test_file_schemas.py
    # (check_schema here cost ~0.3 s of every command's start)
    import jsonschema

    return jsonschema.Draft202012Validator(json.loads(schema_json))


def _describe(err) -> tuple[Path_, str]:
    """(path, what is wrong) of one jsonschema error, in the words of our messages."""
    path = tuple(err.absolute_path)
    v, kw, sub = err.instance, err.validator, err.schema
    if kw == "required":
        missing = [k for k in err.validator_value if not (isinstance(v, Mapping) and k in v)]
        return path + (missing[0] if missing else "?",), "is missing"
    if kw == "additionalProperties" and isinstance(v, Mapping):
        allowed = set(sub.get("properties", {}))
        extra = sorted(str(k) for k in v if k not in allowed)
        return path, f"unknown field(s) {', '.join(extra)}; allowed: {', '.join(sorted(allowed))}"
    if kw in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        return path, f"= {show(v)}: outside the allowed range {_range(sub)}"
    if kw in ("minItems", "maxItems"):
        lo, hi = sub.get("minItems"), sub.get("maxItems")
        want = f"{lo}" if lo == hi else f"{lo if lo is not None else 0} to {hi if hi is not None else 'any number of'}"
        return path, f"= {show(v)}: expected a list of {want} items, got {len(v)}"
    if kw in ("minProperties",):
        return path, f"= {show(v)}: expected at least {sub['minProperties']} entries"
    if kw == "type":
        return path, f"= {show(v)}: expected {_expected(sub)}"
    if kw == "enum":
        return path, f"= {show(v)}: allowed {', '.join(map(repr, err.validator_value))}"
    if kw == "const":
        return path, f"= {show(v)}: expected {err.validator_value!r}"
    if kw == "propertyNames":
        return path, f"has a key that is not a name: {err.message}"
    return path, f"= {show(v)}: {err.message}"


@dataclasses.dataclass(frozen=True)
class Problem:
    """The first problem of a document against a schema, as plain data for a loader that words its
    own messages (``check(..., message=...)``): ``path`` to the value at fault, the jsonschema
    ``keyword`` that failed (``"finite"`` for a number that is not finite), the ``value`` there,
    the failing (sub)schema and the keyword's argument (``expected``, e.g. the ``required`` list);
    ``field`` and ``text`` are this module's own wording (``field`` names the missing key of a
    ``required`` problem)."""

    path: Path_
    keyword: str
    value: Any
    schema: Mapping
    expected: Any
    field: Path_
    text: str


def _relevance_as_text(error) -> tuple:
    """jsonschema's relevance key (exceptions.by_relevance) with the path entries compared as text."""
    return (-len(error.path), tuple(str(p) for p in error.path), error.validator not in ("anyOf", "oneOf"),
            not error._matches_type())


def best_error(errors):
    """jsonschema's best match of ``errors``; its relevance key compares error paths, which fails for a
    str and an int at the same place (a mapping key against a list index, from two anyOf branches):
    then the paths are ranked as text."""
    import jsonschema

    errors = list(errors)
    try:
        return jsonschema.exceptions.best_match(iter(errors))
    except TypeError:
        return jsonschema.exceptions.best_match(iter(errors), key=_relevance_as_text)


def first_problem(data: Any, schema: Mapping, file: str = "<data>") -> Problem | None:
    """The first non-finite number of ``data``, else jsonschema's best match against ``schema``,
    else None. A document nested too deeply for the validator is a ``DataFileError``."""
    bad = first_non_finite(data)
    if bad is not None:
        return Problem(bad[0], "finite", bad[1], {}, None, bad[0],
                       f"= {show(bad[1])}: not a finite number (every number must be finite)")
    import jsonschema

    try:
        errors = list(_validator(json.dumps(schema, sort_keys=True)).iter_errors(data))
    except RecursionError:
        raise DataFileError(f"{file}: nested too deeply") from None
    error = best_error(errors)
    if error is None:
        return None
    field, text = _describe(error)
    return Problem(tuple(error.absolute_path), str(error.validator), error.instance, error.schema,
                   error.validator_value, field, text)


def check(data: Any, schema: Mapping, file: str, *,
          where: Callable[[Path_], tuple[str, str]] | None = None,
          message: Callable[[Problem], str | None] | None = None) -> None:
    """Raise one ``DataFileError`` for the first problem of ``data`` (a document as read from JSON
    or YAML) against ``schema``: ``"{file}: field '{path}' ..."``. ``where(path)`` may split a
    path into a prefix and the field's name in the file's own words (e.g. ``("ligament CFL",
    "params.B")``). ``message(problem)`` may word the whole message itself (a loader whose messages
    predate the schema, with its hints); None falls back to the default wording."""
    problem = first_problem(data, schema, file)
    if problem is None:
        return
    try:
        text = message(problem) if message is not None else None
    except (LookupError, TypeError, ValueError, StopIteration):   # its wording is a nicety; ours always works
        text = None
    if text is not None:
        raise DataFileError(text)
    if where is not None:
        prefix, field = where(problem.field)
        head = f"{file}: {prefix}: " if prefix else f"{file}: "
    else:
        head, field = f"{file}: ", slash_path(problem.field)
    raise DataFileError(f"{head}field '{field}' {problem.text}")
