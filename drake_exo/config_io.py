"""Typed YAML loading with errors that name the file, the field and the reason.

Drake's ``yaml_load_typed`` does the construction; before it runs, the raw YAML is walked
against the schema so that an unknown key or a wrong type is reported with its dotted path
(``controller.K1[0]``) and the file it came from.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

__all__ = ["ConfigError", "check_nonnegative", "check_positive", "load_typed"]


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names file, field and reason."""

    def __init__(self, source: str, field: str, reason: str):
        self.source, self.field, self.reason = source, field, reason
        super().__init__(f"{source}: field '{field}': {reason}")


def _fields_of(schema) -> dict[str, object] | None:
    """Field name -> type for a dataclass or a Drake-bound C++ struct, else None."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}
    return None


def _is_float_literal(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return text.strip().lower() not in ("nan", "inf", "-inf", "+inf", "infinity", "-infinity")


def _check(schema, data, path: str, source: str) -> None:
    fields = _fields_of(schema)
    if fields is not None:
        if not isinstance(data, dict):
            raise ConfigError(source, path or "<root>", f"expected a mapping, got {data!r}")
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ConfigError(
                source,
                f"{path}.{unknown[0]}" if path else unknown[0],
                f"unknown key (known keys: {', '.join(fields)})",
            )
        for name, value in data.items():
            _check(fields[name], value, f"{path}.{name}" if path else name, source)
        return
    origin = typing.get_origin(schema)
    if origin in (list, tuple):
        if not isinstance(data, list):
            raise ConfigError(source, path, f"expected a list, got {data!r}")
        (item,) = typing.get_args(schema)[:1] or (object,)
        for i, value in enumerate(data):
            _check(item, value, f"{path}[{i}]", source)
        return
    if origin is dict:
        if not isinstance(data, dict):
            raise ConfigError(source, path, f"expected a mapping, got {data!r}")
        _, item = typing.get_args(schema)
        for key, value in data.items():
            _check(item, value, f"{path}.{key}", source)
        return
    if origin is typing.Union or origin is types.UnionType:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None:
            return
        errors = []
        for option in options:
            try:
                _check(option, data, path, source)
                return
            except ConfigError as e:
                errors.append(e.reason)
        raise ConfigError(source, path, "; ".join(errors))
    if schema is float:
        if isinstance(data, str) and _is_float_literal(data):
            return  # YAML 1.1 reads 1e-4 (no dot) as a string; Drake converts it
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise ConfigError(source, path, f"expected a number, got {data!r}")
    elif schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ConfigError(source, path, f"expected an integer, got {data!r}")
    elif schema is bool:
        if not isinstance(data, bool):
            raise ConfigError(source, path, f"expected true or false, got {data!r}")
    elif schema is str:
        if not isinstance(data, str):
            raise ConfigError(source, path, f"expected a string, got {data!r}")


def load_typed(schema, *, filename: str | Path | None = None, data: str | None = None,
               defaults=None):
    """Loads ``schema`` from a YAML file or string, checking keys and types first.

    Raises:
        ConfigError: naming the file (or ``<string>``), the dotted field and the reason.
    """
    source = str(filename) if filename is not None else "<string>"
    if filename is not None:
        if not Path(filename).is_file():
            raise ConfigError(source, "<file>", "no such file")
        data = Path(filename).read_text()
    try:
        raw = yaml_load(data=data) if data.strip() else {}
    except Exception as e:
        raise ConfigError(source, "<file>", f"not valid YAML: {e}") from None
    raw = raw if raw is not None else {}
    _check(schema, raw, "", source)
    if typing.get_origin(schema) is dict:
        _, item = typing.get_args(schema)
        return {key: yaml_load_typed(schema=item, data=yaml_dump(value))
                for key, value in raw.items()}
    return yaml_load_typed(schema=schema, data=data or "{}", defaults=defaults)


def check_positive(source: str, field: str, value) -> None:
    """Raises ConfigError unless every entry of ``value`` is > 0."""
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if not v > 0:
            raise ConfigError(source, field, f"must be > 0, got {value!r}")


def check_nonnegative(source: str, field: str, value) -> None:
    """Raises ConfigError unless every entry of ``value`` is >= 0."""
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if not v >= 0:
            raise ConfigError(source, field, f"must be >= 0, got {value!r}")
