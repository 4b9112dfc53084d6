"""A user's system in place of a built-in block: ``controller.kind`` and ``reshaping.kind``.

A kind that is not a built-in name names a class, ``"package.module:ClassName"`` (imported
like any module: installed, or on ``PYTHONPATH``) or ``"path/to/file.py:ClassName"``. A
relative file path is relative to the folder of the scenario file that gives it, or to the
current folder when the kind comes from the command line (``--set``) or from no file. The
class is constructed as ``ClassName(setup, **options)`` (``setup`` the block's
``ControllerSetup`` or ``ReshaperSetup``, ``options`` the section's free-form mapping) and
checked against the block's protocol (ports, sizes, dependencies) before any simulation.
Every failure is a ConfigError naming the field: exit 2 from the CLI.
"""

import hashlib
import importlib
import importlib.util
import inspect
import re
import sys
from collections.abc import Mapping
from pathlib import Path

from pydrake.systems.framework import PortDataType, System

from drake_exo.config_io import ConfigError

__all__ = ["KIND_PATTERN", "check_kind", "check_ports", "construct", "load_class",
           "option_values"]

#: A user class: "<module or file.py>:<ClassName>".
KIND_PATTERN = re.compile(r"^(?P<where>[^:]+|[A-Za-z]:[^:]+):(?P<name>[A-Za-z_]\w*)$")
_HOW = ("a class, 'package.module:ClassName' or 'path/to/file.py:ClassName' (a "
        "relative path is relative to the scenario file's folder, or to the current folder "
        "for --set)")


def check_kind(source: str, field: str, kind: str, builtin: tuple[str, ...]) -> bool:
    """Raises ConfigError(source, field) unless ``kind`` is one of ``builtin`` or names a
    class (``KIND_PATTERN``); returns True for a user class. Nothing is imported here (that
    is ``load_class``, when the diagram is built)."""
    if kind in builtin:
        return False
    if not isinstance(kind, str) or not KIND_PATTERN.match(kind.strip()):
        raise ConfigError(source, field, f"unknown kind {kind!r}: must be one of "
                          f"{', '.join(builtin)}, or {_HOW}")
    return True


def _import_file(path: Path, source: str, field: str):
    """The module of a Python file, executed under a name unique to its path."""
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    name = f"drake_exo_user_{stem}_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(source, field, f"{path} cannot be imported as a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look classes up there
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        del sys.modules[name]
        raise ConfigError(source, field, f"importing {path} raised {type(e).__name__}: "
                          f"{e}") from None
    return module


def load_class(kind: str, source: str, field: str, base_dir: Path) -> type:
    """The class ``kind`` names ("module:Class" or "file.py:Class", see the module
    docstring; a relative file against ``base_dir``). It must be a Drake System subclass.

    Raises:
        ConfigError(source, field): module or file not found, import error, no such class,
            not a class, not a Drake system.
    """
    match = KIND_PATTERN.match(kind.strip())
    if match is None:
        raise ConfigError(source, field, f"unknown kind {kind!r}: must be a built-in name or "
                          f"{_HOW}")
    where, name = match["where"].strip(), match["name"]
    if where.endswith(".py") or "/" in where or "\\" in where:
        path = Path(where).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if not path.is_file():
            raise ConfigError(source, field, f"no such file {path} (from {kind!r}; a relative "
                              f"path is relative to {base_dir})")
        module = _import_file(path.resolve(), source, field)
    else:
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as e:
            raise ConfigError(source, field, f"module {where!r} not found ({e}); is it "
                              "installed or on PYTHONPATH? A file is written "
                              "'path/to/file.py:ClassName'") from None
        except Exception as e:
            raise ConfigError(source, field, f"importing {where!r} raised "
                              f"{type(e).__name__}: {e}") from None
    cls = getattr(module, name, None)
    if cls is None:
        classes = sorted(n for n, v in vars(module).items()
                         if inspect.isclass(v) and issubclass(v, System)
                         and v.__module__ == module.__name__)
        raise ConfigError(source, field, f"{where} has no class {name!r} (its Drake systems: "
                          f"{', '.join(classes) or 'none'})")
    if not inspect.isclass(cls) or not issubclass(cls, System):
        raise ConfigError(source, field, f"{kind!r} is not a Drake system: {name} is "
                          f"{type(cls).__name__ if not inspect.isclass(cls) else cls!r}, "
                          "not a subclass of pydrake.systems.framework.LeafSystem (derive it "
                          "from the protocol's base class)")
    return cls


def option_values(options: Mapping) -> dict:
    """The options as the class receives them: a string that reads as a number is that
    number (YAML 1.1 reads ``1e-3`` as text)."""
    out = {}
    for key, value in options.items():
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                pass
        out[key] = value
    return out


def construct(cls: type, setup, options: Mapping, source: str, field: str,
              options_field: str) -> System:
    """``cls(setup, **options)``; a refused option or a failing constructor is a ConfigError
    (naming ``options_field`` or ``field``)."""
    try:
        signature = inspect.signature(cls)
        signature.bind(setup, **options)
    except TypeError as e:
        raise ConfigError(source, options_field, f"{cls.__name__}(setup, **options) does not "
                          f"take these options {dict(options)!r}: {e}") from None
    except ValueError:
        pass  # no signature to inspect (an extension type): let the call decide
    try:
        system = cls(setup, **options)
    except Exception as e:
        raise ConfigError(source, field, f"constructing {cls.__name__}(setup, **options) "
                          f"raised {type(e).__name__}: {e}") from None
    if not isinstance(system, System):
        raise ConfigError(source, field, f"{cls.__name__}(...) returned "
                          f"{type(system).__name__}, not a Drake system")
    return system


def _sizes(system: System, inputs: bool) -> dict[str, int | None]:
    """Port name -> size (None for an abstract-valued port)."""
    count = system.num_input_ports() if inputs else system.num_output_ports()
    get = system.get_input_port if inputs else system.get_output_port
    ports = (get(i) for i in range(count))
    return {p.get_name(): (p.size() if p.get_data_type() == PortDataType.kVectorValued
                           else None) for p in ports}


def check_ports(system: System, source: str, field: str, inputs: Mapping[str, int],
                outputs: Mapping[str, int], optional_inputs: Mapping[str, int] | None = None,
                optional_outputs: Mapping[str, int | None] | None = None,
                no_feedthrough: tuple[str, ...] = ()) -> None:
    """The protocol: every input of ``inputs`` and no other (but ``optional_inputs``), every
    output of ``outputs`` (and ``optional_outputs`` if present; size None: any), vector
    valued of those sizes; no output in ``no_feedthrough`` depends directly on an input.
    Raises ConfigError(source, field) naming the port and what is wrong."""
    optional_inputs, optional_outputs = optional_inputs or {}, optional_outputs or {}
    name = system.get_name() or type(system).__name__
    what = f"{type(system).__name__} breaks the protocol of {field.split('.')[0]}"
    have_in, have_out = _sizes(system, True), _sizes(system, False)
    for port, size in {**inputs, **optional_inputs}.items():
        if port not in have_in:
            if port in inputs:
                raise ConfigError(source, field, f"{what}: no input port {port!r} (needs "
                                  f"{', '.join(f'{k} ({v})' for k, v in inputs.items())}; "
                                  f"it has {sorted(have_in) or 'none'})")
        elif have_in[port] != size:
            raise ConfigError(source, field, f"{what}: input port {port!r} has size "
                              f"{have_in[port]}, the protocol feeds {size}")
    extra = sorted(set(have_in) - set(inputs) - set(optional_inputs))
    if extra:
        raise ConfigError(source, field, f"{what}: input ports {extra} are not part of it "
                          "(nothing would feed them)")
    for port, size in {**outputs, **optional_outputs}.items():
        if port not in have_out:
            if port in outputs:
                raise ConfigError(source, field, f"{what}: no output port {port!r} (needs "
                                  f"{', '.join(f'{k} ({v})' for k, v in outputs.items())}; "
                                  f"it has {sorted(have_out) or 'none'})")
        elif have_out[port] is None or (size is not None and have_out[port] != size):
            raise ConfigError(source, field, f"{what}: output port {port!r} has size "
                              f"{have_out[port]}, the protocol needs {size}")
    for port in no_feedthrough:
        index = system.GetOutputPort(port).get_index()
        fed = [system.get_input_port(i).get_name() for i in range(system.num_input_ports())
               if system.HasDirectFeedthrough(i, index)]
        if fed:
            raise ConfigError(source, field, f"{what}: output {port!r} of {name} depends "
                              f"directly on input {fed} (declare prerequisites_of_calc: time "
                              "and state only; decide on the input in an update event)")
