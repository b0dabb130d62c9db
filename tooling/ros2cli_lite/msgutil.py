"""Message type import, message -> YAML/CSV, and YAML dict -> message (own rosidl_runtime_py subset)."""
from __future__ import annotations

import array
import importlib
import re
import sys
from typing import Any

import yaml

from ros2cli_lite.errors import CliError

_INT_RANGES = {
    'int8': (-2 ** 7, 2 ** 7 - 1), 'uint8': (0, 2 ** 8 - 1),
    'int16': (-2 ** 15, 2 ** 15 - 1), 'uint16': (0, 2 ** 16 - 1),
    'int32': (-2 ** 31, 2 ** 31 - 1), 'uint32': (0, 2 ** 32 - 1),
    'int64': (-2 ** 63, 2 ** 63 - 1), 'uint64': (0, 2 ** 64 - 1),
    'char': (0, 255), 'octet': (0, 255), 'byte': (0, 255),
}
_FLOATS = ('float', 'double', 'long double', 'float32', 'float64')
_STRING_RE = re.compile(r'^w?string(<=\d+)?$')
_SEQ_RE = re.compile(r'^sequence<(.+?)(?:,\s*(\d+))?>$')
_ARRAY_RE = re.compile(r'^(.+)\[(\d+)\]$')


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Split 'pkg/msg/Name' (or 'pkg/Name') into (pkg, kind, Name) or raise CliError."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or not all(re.match(r'^[A-Za-z_]\w*$', p) for p in parts):
        raise CliError('The passed message type is invalid')
    return parts[0], parts[1], parts[2]


def import_type(type_name: str, kind: str = 'msg') -> type:
    """Return the Python class of an interface type or raise CliError."""
    package, got_kind, name = split_type_name(type_name)
    if got_kind != kind:
        raise CliError('The passed message type is invalid')
    try:
        module = importlib.import_module(f'{package}.{kind}')
        cls = getattr(module, name)
    except (ImportError, AttributeError, ValueError):
        raise CliError('The passed message type is invalid') from None
    if not hasattr(cls, 'get_fields_and_field_types'):
        raise CliError('The passed message type is invalid')
    return cls


def type_name_of(cls_or_msg: Any) -> str:
    """Return 'pkg/msg/Name' of a message class or instance."""
    cls = cls_or_msg if isinstance(cls_or_msg, type) else type(cls_or_msg)
    package = cls.__module__.split('.')[0]
    return f'{package}/msg/{cls.__name__}'


def is_message(value: Any) -> bool:
    """Return True for a generated message instance."""
    return hasattr(value, 'get_fields_and_field_types') and not isinstance(value, type)


# --- message -> ordered dict / YAML / CSV ---------------------------------

def _element_type(field_type: str) -> str:
    seq = _SEQ_RE.match(field_type)
    if seq:
        return seq.group(1)
    arr = _ARRAY_RE.match(field_type)
    return arr.group(1) if arr else field_type


def _no_arr_text(field_type: str, length: int) -> str:
    seq = _SEQ_RE.match(field_type)
    if seq:
        return f'<sequence type: {seq.group(1)}, length: {length}>'
    return f'<array type: {field_type}>'


def _convert(value: Any, field_type: str, truncate: int | None, no_arr: bool, no_str: bool) -> Any:
    if is_message(value):
        return message_to_dict(value, truncate, no_arr, no_str)
    if isinstance(value, (bytes, bytearray)) and len(value) == 1 and not field_type.startswith('sequence'):
        return value
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + '...'
        return value
    if isinstance(value, (list, tuple, array.array)) or type(value).__module__ == 'numpy':
        if hasattr(value, 'tolist') and not isinstance(value, list):
            items = value.tolist()
        else:
            items = list(value)
        if not isinstance(items, list):  # numpy scalar
            return items
        if no_arr:
            return _no_arr_text(field_type, len(items))
        element = _element_type(field_type)
        out = [_convert(v, element, truncate, no_arr, no_str) for v in
               (items[:truncate] if truncate is not None else items)]
        if truncate is not None and len(items) > truncate:
            out.append('...')
        return out
    return value


def message_to_dict(msg: Any, truncate: int | None = None, no_arr: bool = False,
                    no_str: bool = False) -> dict[str, Any]:
    """Return the fields of a message as a nested insertion-ordered dict."""
    return {name: _convert(getattr(msg, name), ftype, truncate, no_arr, no_str)
            for name, ftype in msg.get_fields_and_field_types().items()}


def value_to_yaml(value: Any, truncate: int | None = None, no_arr: bool = False,
                  no_str: bool = False, flow_style: bool = False) -> str:
    """Return the YAML text of a message or field value, as ros2cli prints it."""
    if is_message(value):
        data: Any = message_to_dict(value, truncate, no_arr, no_str)
    else:
        data = _convert(value, '', truncate, no_arr, no_str)
    text = yaml.dump(data, allow_unicode=True, width=sys.maxsize, default_flow_style=flow_style,
                     sort_keys=False)
    if not isinstance(data, (dict, list)) and text.endswith('\n...\n'):
        text = text[:-len('...\n')]  # a bare scalar: print it, not a YAML document end
    return text


def value_to_csv(value: Any, truncate: int | None = None, no_arr: bool = False,
                 no_str: bool = False) -> str:
    """Return the values of a message flattened to one comma-separated line."""
    flat: list[str] = []

    def walk(item: Any) -> None:
        if isinstance(item, dict):
            for sub in item.values():
                walk(sub)
        elif isinstance(item, list):
            for sub in item:
                walk(sub)
        else:
            flat.append(str(item))

    walk(message_to_dict(value, truncate, no_arr, no_str) if is_message(value)
         else _convert(value, '', truncate, no_arr, no_str))
    return ','.join(flat)


# --- YAML dict -> message --------------------------------------------------

def _fail(path: str, reason: str) -> CliError:
    return CliError(f"Failed to populate field '{path}': {reason}")


def _coerce_scalar(value: Any, field_type: str, path: str) -> Any:
    if field_type == 'boolean':
        if isinstance(value, bool):
            return value
        raise _fail(path, f'expected a bool, got {value!r}')
    if field_type in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(path, f'expected a number, got {value!r}')
        return float(value)
    if field_type in _INT_RANGES:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(path, f'expected an integer, got {value!r}')
        low, high = _INT_RANGES[field_type]
        if not low <= value <= high:
            raise _fail(path, f'{value} out of range [{low}, {high}] of {field_type}')
        if field_type == 'octet':
            return bytes([value])
        return value
    if _STRING_RE.match(field_type):
        if isinstance(value, (dict, list)):
            raise _fail(path, f'expected a string, got {value!r}')
        text = value if isinstance(value, str) else ('true' if value is True else 'false' if value is False
                                                     else str(value))
        bound = re.match(r'^w?string<=(\d+)$', field_type)
        if bound and len(text) > int(bound.group(1)):
            raise _fail(path, f'string longer than {bound.group(1)}')
        return text
    return None  # not a scalar type


def _coerce(value: Any, field_type: str, current: Any, path: str, now: Any) -> Any:
    seq = _SEQ_RE.match(field_type)
    arr = None if seq else _ARRAY_RE.match(field_type)
    if seq or arr:
        element = (seq or arr).group(1)
        if not isinstance(value, list):
            raise _fail(path, f'expected a list, got {value!r}')
        if arr and len(value) != int(arr.group(2)):
            raise _fail(path, f'expected {arr.group(2)} values, got {len(value)}')
        if seq and seq.group(2) and len(value) > int(seq.group(2)):
            raise _fail(path, f'at most {seq.group(2)} values, got {len(value)}')
        if _coerce_scalar(0 if element != 'boolean' else False, element, path) is not None \
                or _STRING_RE.match(element):
            return [_coerce_scalar(v, element, f'{path}[{i}]') for i, v in enumerate(value)]
        cls = import_type(element.replace('/', '/msg/', 1) if element.count('/') == 1 else element)
        return [_fill(cls(), v, f'{path}[{i}]', now) for i, v in enumerate(value)]
    scalar = _coerce_scalar(value, field_type, path) if not is_message(current) else None
    if scalar is not None:
        return scalar
    if is_message(current):
        name = type_name_of(current)
        if name == 'builtin_interfaces/msg/Time' and value == 'now' and now is not None:
            return now()
        if name == 'std_msgs/msg/Header' and value == 'auto' and now is not None:
            header = type(current)()
            header.stamp = now()
            return header
        return _fill(type(current)(), value, path, now)
    raise _fail(path, f'unsupported field type {field_type}')


def _fill(msg: Any, values: Any, path: str, now: Any) -> Any:
    if not isinstance(values, dict):
        raise _fail(path or type_name_of(msg), f'expected a dictionary, got {values!r}')
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        sub = f'{path}.{key}' if path else str(key)
        if key not in fields:
            raise CliError(f"Failed to populate field: '{type_name_of(msg)}' has no field '{key}'"
                           + (f" (in '{path}')" if path else ''))
        coerced = _coerce(value, fields[key], getattr(msg, key), sub, now)
        try:
            setattr(msg, key, coerced)
        except (AssertionError, TypeError, ValueError) as exc:
            raise _fail(sub, str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    return msg


def fill_message(cls: type, values: Any, now: Any = None) -> Any:
    """Return a new message of cls with fields set from a dict, type-checked (CliError on mismatch).

    ``now`` (optional callable returning builtin_interfaces/Time) enables the ros2cli
    shorthands ``stamp: now`` and ``header: auto``.
    """
    if values is None:
        values = {}
    if now is None:
        from builtin_interfaces.msg import Time
        now = Time
    return _fill(cls(), values, '', now)


def parse_yaml_dict(text: str) -> dict:
    """Parse a YAML dictionary given on the command line or raise CliError."""
    try:
        values = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(exc, 'problem', None) or 'syntax error'
        raise CliError(f'The passed value needs to be a dictionary in YAML format: {problem}{where}') from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise CliError('The passed value needs to be a dictionary in YAML format')
    return values
