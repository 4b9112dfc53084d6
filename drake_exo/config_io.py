"""Typed YAML loading with errors that name the file, the field and the reason.

Drake's ``yaml_load_typed`` does the construction; before it runs, the raw YAML is walked
against the schema so that an unknown key or a wrong type is reported with its dotted path
(``controller.K1[0]``) and the file it came from.
"""

from __future__ import annotations

import dataclasses
import math
import os
import stat
import types
import typing
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

__all__ = ["COMMAND_LINE", "MAX_CONFIG_BYTES", "ConfigError", "check_finite", "check_input_file",
           "check_nonnegative", "check_positive", "fields_of", "load_typed", "read_text"]

#: The ``source`` of a value given on the command line (``--duration``, ``--out``, ...).
COMMAND_LINE = "command line"
#: Largest YAML file read [bytes] (a scenario, a subjects table): the shipped scenarios are
#: about 2 kB and the longest list a scenario may hold (``human_force.pulses``) fits in a
#: tenth of this; a bigger file is not a scenario, and parsing it would take minutes.
MAX_CONFIG_BYTES = 1 << 20


class ConfigError(ValueError):
    """A configuration file or value is invalid; the message names file, field and reason.

    A ``field`` that starts with ``--`` is a command-line option and is worded as one.
    """

    def __init__(self, source: str, field: str, reason: str):
        self.source, self.field, self.reason = source, field, reason
        what = f"option {field}" if field.startswith("--") else f"field '{field}'"
        super().__init__(f"{source}: {what}: {reason}")


class _YamlStructureError(Exception):
    pass


def _refuse_aliases(text: str) -> None:
    """Raises _YamlStructureError(message) at the first YAML alias (``*name``, also inside a
    merge key ``<<: *name``). An alias shares a node, so nine levels of nine aliases in a
    0.4 kB file stand for 9⁹ nodes: every walk of the loaded tree (the duplicate-key check,
    the schema check) would take minutes. Scenarios need no aliases. The parser's events are
    read one by one, so this costs one pass over the text and builds no tree."""
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        for event in yaml.parse(text, Loader=loader):
            if isinstance(event, yaml.AliasEvent):
                raise _YamlStructureError(
                    f"line {event.start_mark.line + 1}: YAML aliases (*{event.anchor}) are "
                    "not accepted (an alias can stand for an unbounded number of values): "
                    "write the value out")
    except yaml.YAMLError:
        return  # Drake's reader words the syntax error


def _check_duplicate_keys(text: str) -> None:
    """Raises _YamlStructureError(message) at the first mapping that repeats a key: Drake's
    ``yaml_load`` keeps the last value silently, so PyYAML's composer (a dependency of drake
    itself) walks the node tree, which still holds every key with its line. Call it after
    ``_refuse_aliases``: without aliases the tree has as many nodes as the text."""
    import yaml

    try:
        root = yaml.compose(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError:
        return  # Drake's reader words the syntax error
    stack = [root] if root is not None else []
    while stack:
        node = stack.pop()
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key, value in node.value:
                name = getattr(key, "value", None)
                if isinstance(name, str):
                    if name in seen:
                        raise _YamlStructureError(
                            f"duplicate key '{name}' on line {key.start_mark.line + 1} "
                            f"(first on line {seen[name] + 1})")
                    seen[name] = key.start_mark.line
                stack.append(value)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


_FILE_TYPES = ((stat.S_ISDIR, "is a folder, not a file"),
               (stat.S_ISFIFO, "is a FIFO (named pipe), not a regular file"),
               (stat.S_ISCHR, "is a character device (such as /dev/null), not a regular file"),
               (stat.S_ISBLK, "is a block device, not a regular file"),
               (stat.S_ISSOCK, "is a socket, not a regular file"))


def check_input_file(path: str | Path, source: str | None = None, field: str = "<file>",
                     max_bytes: int | None = None, what: str = "file") -> int:
    """Checks that ``path`` (symbolic links followed) is a regular file of at most
    ``max_bytes`` bytes, without opening it (a FIFO would block, /dev/zero never ends);
    returns its size.

    Raises:
        ConfigError: naming ``source`` (default: the path) and ``field``, with what is
            wrong: no such file, a broken link, a folder, a FIFO, a device, too big.
    """
    source = str(path) if source is None else source
    here = "" if source == str(path) else f"{path}: "
    try:
        info = os.stat(path)
    except FileNotFoundError:
        link = os.path.islink(path)
        raise ConfigError(source, field, f"{here}no such {what}" + (
            " (a symbolic link to a missing file)" if link else "")) from None
    except OSError as e:  # a loop of links, a component that is a file, permissions
        raise ConfigError(source, field, f"{here}cannot read: {e.strerror or e}") from None
    for test, reason in _FILE_TYPES:
        if test(info.st_mode):
            raise ConfigError(source, field, f"{here}{reason}")
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(source, field, f"{here}is not a regular file")
    if max_bytes is not None and info.st_size > max_bytes:
        raise ConfigError(source, field, f"{here}is {info.st_size:,} bytes; at most "
                          f"{max_bytes:,} bytes of a {what} are read")
    return info.st_size


def read_text(path: str | Path, source: str | None = None,
              max_bytes: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of ``path`` (a UTF-8 byte-order mark is dropped), a regular file of at
    most ``max_bytes`` bytes.

    Raises:
        ConfigError: naming the file: no such file, not a regular file (a folder, a FIFO,
            a device), too big, unreadable, or not UTF-8 text.
    """
    source = str(path) if source is None else source
    check_input_file(path, source, max_bytes=max_bytes)
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)  # the file may have grown since the check
    except OSError as e:
        raise ConfigError(source, "<file>", f"cannot read: {e.strerror or e}") from None
    if len(raw) > max_bytes:
        raise ConfigError(source, "<file>", f"holds more than {max_bytes:,} bytes")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ConfigError(source, "<file>", f"not UTF-8 text: byte 0x{raw[e.start]:02x} on "
                          f"line {line} (save the file as UTF-8)") from None


def fields_of(schema) -> dict[str, object] | None:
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
    fields = fields_of(schema)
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
               defaults=None, source: str | None = None):
    """Loads ``schema`` from a YAML file or string, checking keys and types first.

    ``source`` names where a string came from in messages (default ``<string>``). Duplicate
    keys are refused; a file holding only comments is an empty mapping (all defaults).

    Raises:
        ConfigError: naming the file (or ``source``), the dotted field and the reason.
    """
    if source is None:
        source = str(filename) if filename is not None else "<string>"
    if filename is not None:
        data = read_text(filename, source)
    elif len(data) > MAX_CONFIG_BYTES:
        raise ConfigError(source, "<file>", f"holds {len(data):,} characters; at most "
                          f"{MAX_CONFIG_BYTES:,} are read")
    try:
        _refuse_aliases(data)
    except _YamlStructureError as e:
        raise ConfigError(source, "<file>", str(e)) from None
    try:
        raw = yaml_load(data=data) if data.strip() else {}
    except Exception as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConfigError(source, "<file>", f"not valid YAML: {reason}") from None
    try:
        _check_duplicate_keys(data)
    except _YamlStructureError as e:
        raise ConfigError(source, "<file>", str(e)) from None
    if raw is None:  # only comments
        raw, data = {}, "{}"
    _check(schema, raw, "", source)
    try:
        if typing.get_origin(schema) is dict:
            _, item = typing.get_args(schema)
            return {key: yaml_load_typed(schema=item, data=yaml_dump(value))
                    for key, value in raw.items()}
        return yaml_load_typed(schema=schema, data=data or "{}", defaults=defaults)
    except RuntimeError as e:  # a value Drake's reader refuses after our schema walk
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConfigError(source, "<file>", f"not a valid {getattr(schema, '__name__', 'file')}"
                          f": {reason}") from None


def _entries(value) -> list:
    return list(value) if isinstance(value, (list, tuple)) else [value]


def check_finite(source: str, field: str, value) -> None:
    """Raises ConfigError unless every entry of ``value`` is a finite number."""
    for v in _entries(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(source, field, f"must be a finite number, got {value!r}")


def _check_bounds(source: str, field: str, value, allow_inf: bool, minimum, maximum,
                  unit: str) -> None:
    for v in _entries(value):
        if math.isinf(v) and allow_inf and v > 0:
            continue
        if not math.isfinite(v):
            raise ConfigError(source, field, f"must be finite, got {value!r}")
        if minimum is not None and v < minimum:
            raise ConfigError(source, field, f"must be >= {minimum:g}{unit}, got {value!r}")
        if maximum is not None and v > maximum:
            raise ConfigError(source, field, f"must be <= {maximum:g}{unit}, got {value!r}")


def check_positive(source: str, field: str, value, *, allow_inf: bool = False,
                   minimum: float | None = None, maximum: float | None = None,
                   unit: str = "") -> None:
    """Raises ConfigError unless every entry of ``value`` is finite and > 0 (and within
    [``minimum``, ``maximum``] when given). NaN is always refused; +inf only with
    ``allow_inf``, for fields whose docstring gives inf a meaning."""
    for v in _entries(value):
        if not v > 0:
            raise ConfigError(source, field, f"must be > 0, got {value!r}")
    _check_bounds(source, field, value, allow_inf, minimum, maximum, unit)


def check_nonnegative(source: str, field: str, value, *, allow_inf: bool = False,
                      maximum: float | None = None, unit: str = "") -> None:
    """Raises ConfigError unless every entry of ``value`` is finite and >= 0 (and at most
    ``maximum`` when given); see ``check_positive`` for ``allow_inf``."""
    for v in _entries(value):
        if not v >= 0:
            raise ConfigError(source, field, f"must be >= 0, got {value!r}")
    _check_bounds(source, field, value, allow_inf, None, maximum, unit)
