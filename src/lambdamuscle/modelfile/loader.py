"""Read a model file: TOML, command-line overrides, NaN/infinity scan, unknown keys (with the
closest allowed name), then pydantic validation, every error turned into one line naming the
file and the TOML path of the field."""

from __future__ import annotations

import math
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from lambdamuscle.modelfile.errors import ModelFileError, fmt_path, suggest
from lambdamuscle.modelfile.paths import LIMITS, input_file_problem
from lambdamuscle.modelfile.schema import ModelSpec

__all__ = ["apply_override", "parse_override", "read_toml", "validate_spec"]

MAX_FILE_BYTES = LIMITS["model file"]


def read_toml(path: str | Path) -> dict:
    path = Path(path)
    problem = input_file_problem(path, "model file")
    if problem == "no such file":
        raise ModelFileError("no such model file", file=path)
    if problem is not None:
        raise ModelFileError(problem, file=path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)  # bounded even if the file grew meanwhile
    except OSError as exc:
        raise ModelFileError(f"cannot read the model file ({exc.strerror})", file=path) from None
    if len(data) > MAX_FILE_BYTES:
        raise ModelFileError(f"larger than {MAX_FILE_BYTES // 2**20} MiB; not a model file",
                             file=path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(f"not UTF-8 text (byte {exc.start}); a model file is TOML",
                             file=path) from None
    return parse_toml_text(text, path)


def parse_toml_text(text: str, file=None) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"invalid TOML: {exc}", file=file) from None
    except RecursionError:
        raise ModelFileError("invalid TOML: nested too deeply", file=file) from None


# ------------------------------------------------------------------------------ overrides
_KEY = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


def _split_path(text: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in text.split("."):
        m = _KEY.fullmatch(piece)
        if m is None:
            raise ModelFileError(f"--set {text!r}: a key path looks like analysis.t_end or "
                                 "materials[0].parameters.mu")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """'analysis.t_end=0.02' -> (['analysis', 't_end'], 0.02); the value is TOML (a bare
    word is a string)."""
    if "=" not in text:
        raise ModelFileError(f"--set {text!r}: expected KEY=VALUE, e.g. analysis.t_end=0.05")
    key, value = text.split("=", 1)
    path = _split_path(key.strip())
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        parsed = value.strip()
    return path, parsed


def apply_override(raw: dict, path: list[str | int], value) -> None:
    node: Any = raw
    for i, key in enumerate(path[:-1]):
        nxt = path[i + 1]
        if isinstance(key, int):
            if not isinstance(node, list) or key >= len(node):
                raise ModelFileError(f"--set: {fmt_path(path[: i + 1])} does not exist")
            node = node[key]
            continue
        if not isinstance(node, dict):
            raise ModelFileError(f"--set: {fmt_path(path[:i])} is not a table")
        if key not in node:
            if isinstance(nxt, int):
                raise ModelFileError(f"--set: {fmt_path(path[: i + 1])} does not exist")
            node[key] = {}
        node = node[key]
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ModelFileError(f"--set: {fmt_path(path)} does not exist")
    elif not isinstance(node, dict):
        raise ModelFileError(f"--set: {fmt_path(path[:-1])} is not a table")
    node[last] = value


# ------------------------------------------------------------------------------ scans
def check_finite(data, path=()) -> None:
    """NaN or infinity anywhere is an error naming its path."""
    if isinstance(data, float) and not math.isfinite(data):
        raise ModelFileError("NaN and infinity are not allowed in a model file; allowed: "
                             "finite numbers",
                             path=path, value=data)
    if isinstance(data, dict):
        for k, v in data.items():
            check_finite(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            check_finite(v, (*path, i))


def _unwrap(ann):
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _is_model(ann) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def check_keys(data, ann, path=()) -> None:
    """Unknown keys, with the closest allowed one, before pydantic sees the data."""
    ann = _unwrap(ann)
    origin = typing.get_origin(ann)
    if _is_model(ann):
        if not isinstance(data, dict):
            return
        fields = ann.model_fields
        for key, value in data.items():
            if key not in fields:
                allowed = ", ".join(fields)
                raise ModelFileError(f"unknown key {key!r}{suggest(key, fields)}; allowed "
                                     f"keys here: {allowed}", path=(*path, key), value=value)
            check_keys(value, fields[key].annotation, (*path, key))
    elif origin is list and isinstance(data, list):
        (item,) = typing.get_args(ann) or (Any,)
        for i, v in enumerate(data):
            check_keys(v, item, (*path, i))
    elif origin is dict and isinstance(data, dict):
        args = typing.get_args(ann)
        if len(args) == 2:
            for k, v in data.items():
                check_keys(v, args[1], (*path, k))
    elif origin in (typing.Union, types.UnionType):
        members = [_unwrap(a) for a in typing.get_args(ann)]
        models = [m for m in members if _is_model(m)]
        if not models or not isinstance(data, dict):
            for m in members:
                if typing.get_origin(m) in (list, dict):
                    check_keys(data, m, path)
            return
        if len(models) == 1:
            check_keys(data, models[0], path)
            return
        tag = data.get("type")
        for m in models:
            f = m.model_fields.get("type")
            if f is not None and tag in typing.get_args(f.annotation):
                check_keys(data, m, path)
                return


# ------------------------------------------------------------------------------ pydantic
def _describe_type(v) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(v), type(v).__name__)


def _walk_path(raw, loc) -> list[str | int]:
    """Map pydantic's loc to the TOML path, dropping union tags that are not keys."""
    out: list[str | int] = []
    node = raw
    for j, item in enumerate(loc):
        last = j == len(loc) - 1
        in_dict = isinstance(node, dict) and item in node
        in_list = isinstance(node, list) and isinstance(item, int) and 0 <= item < len(node)
        if in_dict or in_list:
            out.append(item)
            node = node[item]
        elif last and isinstance(node, dict) and isinstance(item, str) and \
                not item.startswith(("function-", "list[", "dict[", "tagged-union")):
            out.append(item)  # a missing key
        else:
            continue  # a union member tag
    return out


_KIND = {"float_type": "a number", "float_parsing": "a number", "int_type": "an integer",
         "int_parsing": "an integer", "int_from_float": "an integer",
         "string_type": "a string", "bool_type": "true or false",
         "list_type": "an array", "dict_type": "a table", "model_type": "a table",
         "model_attributes_type": "a table"}


def _message(err: dict) -> str:
    t = err["type"]
    ctx = err.get("ctx") or {}
    if t == "model_file":
        return str(ctx.get("m", err["msg"]))
    if t == "missing":
        return "is required"
    if t in _KIND:
        return f"must be {_KIND[t]}, not {_describe_type(err.get('input'))}"
    if t == "literal_error":
        expected = str(ctx.get("expected", ""))
        choices = re.findall(r"'([^']*)'|(\b\d+\b)", expected)
        names = [a or b for a, b in choices]
        hint = suggest(err.get("input"), names) if isinstance(err.get("input"), str) else ""
        return f"not allowed{hint}; allowed: {expected.replace(' or ', ', ')}"
    if t in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
              "less_than_equal": "<="}[t]
        key = {"greater_than": "gt", "greater_than_equal": "ge", "less_than": "lt",
               "less_than_equal": "le"}[t]
        return f"must be {op} {ctx.get(key)}"
    if t in ("too_short", "too_long"):
        lo = ctx.get("min_length")
        hi = ctx.get("max_length")
        n = ctx.get("actual_length")
        want = f"{lo}" if t == "too_short" else f"at most {hi}"
        if t == "too_short" and lo == 1:
            want = "at least 1"
        return f"must have {want} item{'s' if (lo or hi) != 1 else ''} (has {n})"
    if t == "union_tag_invalid":
        tag = str(ctx.get("tag"))
        expected = str(ctx.get("expected_tags", ""))
        names = re.findall(r"'([^']*)'", expected)
        return f"unknown type {tag!r}{suggest(tag, names)}; allowed: {expected}"
    if t == "union_tag_not_found":
        return f"needs a 'type' key ({ctx.get('discriminator', 'type')})"
    if t == "string_pattern_mismatch":
        return "must be a name of letters, digits and underscores, starting with a letter"
    if t in ("value_error", "assertion_error"):
        return re.sub(r"^(Value|Assertion) error, ", "", err["msg"])
    if t == "extra_forbidden":
        return "unknown key"
    return err["msg"]


def validate_spec(raw: dict, file=None) -> ModelSpec:
    try:
        check_finite(raw)
        check_keys(raw, ModelSpec)
    except ModelFileError as exc:
        raise exc.with_context(file) from None
    try:
        return ModelSpec.model_validate(raw)
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        first = errors[0]
        path = _walk_path(raw, first["loc"])
        value = ModelFileError._UNSET
        if first["type"] != "missing" and "input" in first and path and \
                not isinstance(first["input"], dict):
            value = first["input"]
        msg = _message(first)
        if len(errors) > 1:
            msg += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
        raise ModelFileError(msg, file=file, path=path, value=value) from None
