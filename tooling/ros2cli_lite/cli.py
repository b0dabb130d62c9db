"""`ros2` command dispatcher: run, launch, topic, node, interface, pkg."""
from __future__ import annotations

import argparse
import signal
import sys

from ros2cli_lite.errors import CliError

COMMANDS = {
    'run': 'Run a package specific executable',
    'launch': 'Run a launch file',
    'topic': 'Various topic related sub-commands',
    'node': 'Various node related sub-commands',
    'interface': 'Show information about ROS interfaces',
    'pkg': 'Various package related sub-commands',
}


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit code 2, like ros2cli."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        sys.stderr.write(f'{self.prog}: error: {message}\n')
        sys.exit(2)


def make_parser(prog: str, description: str | None = None) -> argparse.ArgumentParser:
    """Return an argument parser with ros2cli-like error handling."""
    return _Parser(prog=prog, description=description,
                   formatter_class=argparse.RawDescriptionHelpFormatter)


def _usage() -> str:
    lines = ['usage: ros2 [-h] Call `ros2 <command> -h` for more detailed usage. ...', '',
             'ros2 is an extensible command-line tool for ROS 2 (ros2cli_lite subset).', '',
             'Commands:']
    lines += [f'  {name:<10} {text}' for name, text in COMMANDS.items()]
    lines += ['', '  Call `ros2 <command> -h` for more detailed usage.']
    return '\n'.join(lines)


def _raise_keyboard_interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run one ros2 command; return the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage())
        return 0 if argv else 1
    command, rest = argv[0], argv[1:]
    # Ctrl-C works even if the parent started us with SIGINT ignored (background jobs of scripts).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if command != 'launch':
        # SIGTERM like Ctrl-C, so the CLI's node leaves the graph at once (not at lease expiry).
        signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    if command not in COMMANDS:
        sys.stderr.write(f"ros2: error: invalid choice: '{command}' (choose from "
                         + ', '.join(f"'{c}'" for c in COMMANDS) + ')\n')
        return 2
    try:
        if command == 'run':
            from ros2cli_lite.verb_run import main as verb
        elif command == 'launch':
            from ros2cli_lite.launch_yaml import main as verb
        elif command == 'topic':
            from ros2cli_lite.verb_topic import main as verb
        elif command == 'node':
            from ros2cli_lite.verb_node import main as verb
        elif command == 'interface':
            from ros2cli_lite.verb_interface import main as verb
        else:
            from ros2cli_lite.verb_pkg import main as verb
        return int(verb(rest) or 0)
    except CliError as exc:
        sys.stderr.write(f'{exc}\n')
        return exc.code
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:
        return 0
