"""Checks a YAML file against a typed schema before Drake's ``yaml_load_typed`` reads it, so a
bad file is one line naming the file and the key (``yaml_load_typed`` names neither).

A schema is a dataclass or a pydrake class serialized by ``yaml_load_typed`` (it lists its
fields in ``__fields__``, e.g. ``CameraConfig``, ``Transform``); a tagged variant (``!Rpy``,
``!FovDegrees``) is a mapping whose tag names one of the union's classes. Drake-free: the
schemas are only introspected.
"""

from __future__ import annotations

import dataclasses as dc
import math
import types
import typing

import yaml


class SchemaError(ValueError):
    """A YAML file that does not fit its schema; the message is one line naming the key."""


@dc.dataclass(frozen=True)
class Tagged:
    """A YAML node with a ``!Tag``: the tag's name and the node's value."""

    tag: str
    value: object


class _Loader(yaml.SafeLoader):
    """Safe YAML with every ``!Tag`` read as :class:`Tagged`."""


def _tagged(loader: _Loader, suffix: str, node: yaml.Node) -> Tagged:
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
    return Tagged(suffix, value)


_Loader.add_multi_constructor("!", _tagged)


def parse_yaml(text: str, source: str):
    """The tree of ``text`` (mappings, lists, scalars, :class:`Tagged`); a parse error is a
    SchemaError ``source:line:column: not valid YAML (problem)``."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or type(error).__name__
        raise SchemaError(f"{source}{where}: not valid YAML ({problem})") from None


def schema_fields(schema) -> dict[str, object] | None:
    """Field name -> type of a schema class, or None when ``schema`` is not one."""
    if dc.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints.get(f.name, f.type) for f in dc.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(fields, tuple | list) and all(hasattr(f, "name") for f in fields):
        return {f.name: f.type for f in fields}
    return None


def is_transform(schema) -> bool:
    """A pose schema (Drake's ``schema.Transform``: translation and rotation)."""
    fields = schema_fields(schema)
    return fields is not None and {"translation", "rotation"} <= set(fields)


#: Vector fields of Drake's schema classes that hold exactly 3 numbers (``Transform``'s
#: ``translation``, ``Rotation.Rpy``'s ``deg``, ``AngleAxis``'s ``axis``).
VECTOR3 = ("translation", "deg", "axis")

#: How a pose is written, for the messages.
POSE_FORMAT = "{translation: [x, y, z], rotation: !Rpy {deg: [roll, pitch, yaw]}} (m, degrees)"


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _union_args(kind) -> tuple:
    if typing.get_origin(kind) is typing.Union or isinstance(kind, types.UnionType):
        return typing.get_args(kind)
    return ()


def check_tree(schema, data, prefix: str, old: dict[str, str] | None = None) -> None:
    """Raises SchemaError naming ``prefix.key`` for the first key of ``data`` unknown to
    ``schema`` or of the wrong type. ``old``: dotted keys of an older format -> what replaces
    them, so such a key is named with its replacement."""
    fields = schema_fields(schema)
    if data is None:
        return
    if not isinstance(data, dict):
        raise SchemaError(f"{prefix or 'the file'} must be a mapping of settings, got {data!r:.60}")
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if old and name in old:
            raise SchemaError(f"{name} is from an older format: {old[name]}")
        if key not in fields:
            raise SchemaError(f"{name} is not a setting (known: {', '.join(fields)})")
        check_value(fields[key], value, name, old)
        vector = key in VECTOR3 and not dc.is_dataclass(schema) and isinstance(value, list)
        if vector and len(value) != 3:
            raise SchemaError(f"{name} needs 3 numbers, got {value!r:.60}")


def check_value(kind, value, name: str, old: dict[str, str] | None = None) -> None:
    """Raises SchemaError when ``value`` cannot be the setting ``name`` of type ``kind``."""
    if kind is typing.Any:
        return
    args = _union_args(kind)
    if args:
        if value is None and type(None) in args:
            return
        options = [a for a in args if a is not type(None)]
        if isinstance(value, Tagged):
            matches = [a for a in options if getattr(a, "__name__", "") == value.tag]
            if not matches:
                names = ", ".join(f"!{getattr(a, '__name__', a)}" for a in options)
                raise SchemaError(f"{name}: !{value.tag} is not one of {names}")
            check_value(matches[0], value.value, name, old)
            return
        errors = []
        for option in options:
            try:
                check_value(option, value, name, old)
                return
            except SchemaError as error:
                errors.append(str(error))
        raise SchemaError(errors[0])
    if isinstance(value, Tagged):
        check_value(kind, value.value, name, old)
        return
    if is_transform(kind) and isinstance(value, list):
        raise SchemaError(
            f"{name} is a pose {POSE_FORMAT}, not a list of numbers in radians (the older format)"
        )
    if schema_fields(kind) is not None:
        check_tree(kind, value, name, old)
        return
    origin = typing.get_origin(kind)
    if origin in (list, tuple) or getattr(kind, "__name__", "") == "ndarray":
        item = (typing.get_args(kind) or (float,))[0]
        if not isinstance(value, list):
            raise SchemaError(f"{name} must be a list, got {value!r:.60}")
        for v in value:
            check_value(item, v, f"{name}[]", old)
        return
    if origin is dict:
        if not isinstance(value, dict):
            raise SchemaError(f"{name} must be a mapping, got {value!r:.60}")
        for k, v in value.items():
            check_value(typing.get_args(kind)[1], v, f"{name}.{k}", old)
        return
    _check_scalar(kind, value, name)


def _check_scalar(kind, value, name: str) -> None:
    if kind is float and not _is_number(value):
        raise SchemaError(f"{name} must be a finite number, got {value!r:.60}")
    if kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
        raise SchemaError(f"{name} must be a whole number, got {value!r:.60}")
    if kind is bool and not isinstance(value, bool):
        raise SchemaError(f"{name} must be true or false, got {value!r:.60}")
    if kind is str and not isinstance(value, str):
        raise SchemaError(f"{name} must be text, got {value!r:.60}")


def plain_tree(tree):
    """``tree`` with each :class:`Tagged` node written as ``{"!Tag": value}``: JSON-able, the
    tag kept (``rotation: !Rpy {deg: [...]}`` -> ``{"rotation": {"!Rpy": {"deg": [...]}}}``)."""
    if isinstance(tree, Tagged):
        return {f"!{tree.tag}": plain_tree(tree.value)}
    if isinstance(tree, dict):
        return {str(k): plain_tree(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [plain_tree(v) for v in tree]
    return tree
