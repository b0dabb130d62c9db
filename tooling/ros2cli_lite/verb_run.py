"""`ros2 run [--prefix P] PKG EXE [args...]`: exec lib/PKG/EXE found through the ament index."""
from __future__ import annotations

import os
import shlex
import sys

from ros2cli_lite import ament
from ros2cli_lite.cli import make_parser
from ros2cli_lite.errors import CliError


def main(argv: list[str]) -> int:
    """Replace this process with the executable so signals reach it directly."""
    parser = make_parser('ros2 run', 'Run a package specific executable')
    parser.add_argument('--prefix', help='Prefix command, which should go before the executable')
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument('argv', nargs='*', help='Pass arbitrary arguments to the executable')
    # Everything after PKG EXE (including --ros-args and -flags) belongs to the executable.
    own, rest, positionals = [], list(argv), 0
    while rest and positionals < 2:
        item = rest.pop(0)
        own.append(item)
        if item == '--prefix' and rest:
            own.append(rest.pop(0))
        elif item.startswith('--prefix='):
            pass
        elif item in ('-h', '--help'):
            break
        elif not item.startswith('-'):
            positionals += 1
    args = parser.parse_args(own)
    try:
        ament.package_prefix(args.package_name)
    except CliError:
        raise CliError(f"Package '{args.package_name}' not found") from None
    path = ament.find_executable(args.package_name, args.executable_name)
    cmd = (shlex.split(args.prefix) if args.prefix else []) + [path] + rest
    sys.stdout.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as exc:
        raise CliError(f"Failed to execute '{cmd[0]}': {exc.strerror}") from None
    return 1
