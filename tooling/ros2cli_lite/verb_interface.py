"""`ros2 interface list|packages|package|show`."""
from __future__ import annotations

import re

from ros2cli_lite import ament
from ros2cli_lite.cli import make_parser
from ros2cli_lite.errors import CliError

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration'}
_FIELD_RE = re.compile(r'^\s*([A-Za-z_][\w/]*)(\[[^\]]*\])?(<=\d+)?\s+[A-Za-z_]\w*(\s|$)')


def _nested_type(line: str, package: str) -> str | None:
    """Return 'pkg/msg/Name' of a non-primitive field declared by a line, else None."""
    code = line.split('#', 1)[0]
    if not code.strip() or '=' in code.split(None, 2)[-1][:1]:
        return None
    match = _FIELD_RE.match(code)
    if not match or re.match(r'^\s*\S+\s+\S+\s*=', code):
        return None  # not a field, or a constant
    base = match.group(1)
    if base in _PRIMITIVES:
        return None
    if base == 'Header':
        return 'std_msgs/msg/Header'
    if '/' in base:
        pkg, name = base.split('/', 1)
        return f'{pkg}/msg/{name.split("/")[-1]}'
    return f'{package}/msg/{base}'


def _show_lines(path: str, package: str, indent: int, all_comments: bool, no_comments: bool) -> list[str]:
    with open(path, encoding='utf-8') as handle:
        text = handle.read().rstrip()
    out = []
    for raw in text.splitlines():
        line = raw.rstrip()
        keep_comments = (indent == 0 or all_comments) and not no_comments
        if not keep_comments:
            line = line.split('#', 1)[0].rstrip() if not line.lstrip().startswith('---') else line
            if not line.strip():
                continue
        out.append('\t' * indent + line)
        nested = _nested_type(raw, package)
        if nested is not None:
            try:
                sub_path = ament.interface_path(nested)
            except CliError:
                continue
            out += _show_lines(sub_path, nested.split('/')[0], indent + 1, all_comments, no_comments)
    return out


def main(argv: list[str]) -> int:
    """Dispatch the interface verbs."""
    parser = make_parser('ros2 interface', 'Show information about ROS interfaces')
    sub = parser.add_subparsers(dest='verb', metavar='Commands')
    lst = sub.add_parser('list', help='List all interface types available')
    lst.add_argument('-m', '--only-msgs', action='store_true')
    lst.add_argument('-s', '--only-srvs', action='store_true')
    lst.add_argument('-a', '--only-actions', action='store_true')
    sub.add_parser('packages', help='Output a list of packages that provide interfaces')
    pkg = sub.add_parser('package', help='Output a list of available interface types within one package')
    pkg.add_argument('package_name')
    show = sub.add_parser('show', help='Output the interface definition')
    show.add_argument('type', help='Show an interface definition (e.g. "std_msgs/msg/String")')
    group = show.add_mutually_exclusive_group()
    group.add_argument('--all-comments', action='store_true',
                       help='Show all comments, including for nested interface definitions')
    group.add_argument('--no-comments', action='store_true', help='Show no comments or whitespace')
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    if args.verb == 'show':
        path = ament.interface_path(args.type)
        package = args.type.split('/')[0]
        print('\n'.join(_show_lines(path, package, 0, args.all_comments, args.no_comments)))
        return 0
    if args.verb == 'packages':
        for name in ament.interface_packages():
            print(name)
        return 0
    if args.verb == 'package':
        if args.package_name not in ament.interface_packages():
            raise CliError(f"Unknown package '{args.package_name}'")
        for entry in ament.interfaces(args.package_name):
            print(f'{args.package_name}/{entry}')
        return 0
    kinds = [('msg', 'Messages'), ('srv', 'Services'), ('action', 'Actions')]
    only = [k for k, flag in (('msg', args.only_msgs), ('srv', args.only_srvs), ('action', args.only_actions)) if flag]
    grouped: dict[str, list[str]] = {k: [] for k, _ in kinds}
    for package in ament.interface_packages():
        for entry in ament.interfaces(package):
            kind = entry.split('/')[0]
            if kind in grouped:
                grouped[kind].append(f'{package}/{entry}')
    for kind, title in kinds:
        if only and kind not in only:
            continue
        if grouped[kind]:
            print(f'{title}:')
            for name in sorted(grouped[kind]):
                print(f'    {name}')
    return 0
