"""ROS 2 message definitions in the MCAP "ros2msg" schema encoding.

A schema is the type's .msg text followed by the text of every type it uses,
each after a line of 80 '=' and a line ``MSG: pkg/Name`` — the layout Foxglove
and rosbag2 expect. Definitions are read from ``share/<pkg>/msg/<Name>.msg``.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

SEPARATOR = '=' * 80
BUILTIN_TYPES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
                 'uint32', 'int64', 'uint64', 'string', 'wstring'}


def _field_types(text: str, package: str) -> list[str]:
    """Return the non-builtin types (pkg/Name) used by the fields of a .msg text."""
    types = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2 or '=' in tokens[1] or tokens[0] == '---':
            continue  # blank, comment, constant or service separator
        base = re.sub(r'(<=\d+)?(\[[^\]]*\])?$', '', tokens[0])
        if base in BUILTIN_TYPES:
            continue
        if base == 'Header':
            base = 'std_msgs/Header'
        elif '/' not in base:
            base = f'{package}/{base}'
        types.append(base.replace('/msg/', '/'))
    return types


def ros2msg_schema(type_name: str, share_dir_of: Callable[[str], Path]) -> str:
    """Return the ros2msg schema text of ``pkg/msg/Name`` (or ``pkg/Name``)."""
    package, name = type_name.split('/')[0], type_name.split('/')[-1]

    def definition(pkg: str, msg: str) -> str:
        return (Path(share_dir_of(pkg)) / 'msg' / f'{msg}.msg').read_text()

    root = definition(package, name)
    parts = [root.rstrip('\n')]
    seen: set[str] = set()
    pending = _field_types(root, package)
    while pending:
        dep = pending.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        pkg, msg = dep.split('/')
        text = definition(pkg, msg)
        parts.append(f'{SEPARATOR}\nMSG: {pkg}/{msg}\n{text.rstrip(chr(10))}')
        pending.extend(_field_types(text, pkg))
    return '\n'.join(parts) + '\n'
