"""`ros2 node list [-a] [-c]`."""
from __future__ import annotations

from ros2cli_lite.cli import make_parser
from ros2cli_lite.graph import DEFAULT_SPIN_TIME, cli_node, discover, is_hidden_name


def node_names(node, spin_time: float) -> list[str]:
    """Return the sorted full names of the nodes in the graph (this CLI's own node excluded)."""
    own = node.get_fully_qualified_name()

    def snapshot() -> list[str]:
        names = set()
        for name, namespace in node.get_node_names_and_namespaces():
            full = namespace.rstrip('/') + '/' + name
            if full != own:
                names.add(full)
        return sorted(names)

    return discover(node, spin_time, snapshot)


def main(argv: list[str]) -> int:
    """Print the nodes, one full name per line."""
    parser = make_parser('ros2 node', 'Various node related sub-commands')
    sub = parser.add_subparsers(dest='verb', metavar='Commands')
    lst = sub.add_parser('list', help='Output a list of available nodes')
    lst.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    lst.add_argument('-c', '--count-nodes', action='store_true', help='Only display the number of nodes discovered')
    lst.add_argument('--spin-time', type=float, default=DEFAULT_SPIN_TIME,
                     help='Spin time in seconds to wait for discovery')
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    with cli_node('node') as node:
        names = node_names(node, args.spin_time)
    if not args.all:
        names = [n for n in names if not is_hidden_name(n)]
    if args.count_nodes:
        print(len(names))
    else:
        for name in names:
            print(name)
    return 0
