"""`ros2 pkg list|prefix|executables`."""
from __future__ import annotations

import os

from ros2cli_lite import ament
from ros2cli_lite.cli import make_parser
from ros2cli_lite.errors import CliError


def main(argv: list[str]) -> int:
    """Dispatch the pkg verbs."""
    parser = make_parser('ros2 pkg', 'Various package related sub-commands')
    sub = parser.add_subparsers(dest='verb', metavar='Commands')
    sub.add_parser('list', help='Output a list of available packages')
    prefix = sub.add_parser('prefix', help='Output the prefix path of a package')
    prefix.add_argument('package_name')
    prefix.add_argument('--share', action='store_true', help='Show share directory for the package')
    exe = sub.add_parser('executables', help='Output a list of package specific executables')
    exe.add_argument('package_name', nargs='?')
    exe.add_argument('--full-path', action='store_true', help='Output the full path of the executables')
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    if args.verb == 'list':
        for name in ament.package_names():
            print(name)
        return 0
    if args.verb == 'prefix':
        try:
            path = ament.package_share(args.package_name) if args.share \
                else ament.package_prefix(args.package_name)
        except CliError:
            raise CliError('Package not found') from None
        print(path)
        return 0
    packages = [args.package_name] if args.package_name else ament.package_names()
    for package in packages:
        try:
            paths = ament.executables(package)
        except CliError:
            raise CliError('Package not found') from None
        lib = os.path.join(ament.package_prefix(package), 'lib', package)
        for path in paths:
            print(path if args.full_path else f'{package} {os.path.relpath(path, lib)}')
    return 0
