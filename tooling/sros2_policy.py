#!/usr/bin/env python3
"""SROS2 access-control policy of the formation: generate it from a live graph, read it, compare.

    # regenerate after a topic change (5 robots = the most the mission supports, recorder on):
    ROS_DOMAIN_ID=161 ros2 launch formation_sim mission.launch.yaml robots:=5 record:=true &
    python tooling/sros2_policy.py generate --out src/formation_sim/security/policy.xml
    # compare a running mission with the policy (exit 1 and the differences if they differ):
    python tooling/sros2_policy.py check --policy src/formation_sim/security/policy.xml --robots 3

Policy shape (the format `ros2 security create_permission` consumes, version 0.2.0): one
enclave per node process, /formation/<namespace>/<node>, with one profile (ns, node) that
lists, fully qualified:
  * topics publish="ALLOW": exactly the topics the node publishes, including the ROS-internal
    /rosout and /parameter_events every rclpy node publishes (a secured node cannot create them
    otherwise);
  * topics subscribe="ALLOW": exactly the topics it subscribes, including /clock (use_sim_time:
    every node of the mission, the sim too, runs on sim time);
  * services reply="ALLOW": exactly the services it serves (rclpy's parameter services and
    ~/get_type_description, and the sim's /sim/set_door);
  * services request="ALLOW": the services it calls (none in the mission).
Nothing else is granted (SROS2's default is DENY). A 5-robot policy covers every supported
robot count: with fewer robots the profiles of the absent robots' nodes and the grants on
absent robots' topics (/robot3/..., /robot4/...) are unused; nothing outside the formation
is granted. `check --robots N` compares the live graph with the policy restricted to robots
0..N-1 (topics and nodes of other robots dropped), exactly: no missing and no extra entry.
"""
from __future__ import annotations

import argparse
import re
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROBOT_RE = re.compile(r'(?:^|/|_)robot(\d+)(?:/|$)')
KINDS = ('publish', 'subscribe', 'reply', 'request')


def enclave_path(node: str) -> str:
    """Enclave of a node: /formation + its fully qualified name."""
    return '/formation' + node


def robot_of(name: str) -> int | None:
    """Index of the robot a topic, service or node name belongs to (robotK anywhere), else None."""
    m = ROBOT_RE.search(name)
    return int(m.group(1)) if m else None


def live_graph(node, settle: float = 3.0, expect: int = 0, timeout: float = 60.0) -> dict[str, dict[str, set]]:
    """Return {fully qualified node: {publish, subscribe, reply, request: set of names}} of the graph."""
    import rclpy
    deadline = time.monotonic() + timeout
    end = time.monotonic() + settle
    while time.monotonic() < end or (expect and len(node.get_node_names()) - 1 < expect
                                     and time.monotonic() < deadline):
        rclpy.spin_once(node, timeout_sec=0.1)
    graph = {}
    for name, ns in node.get_node_names_and_namespaces():
        if name == node.get_name() and ns == node.get_namespace():
            continue
        full = ns.rstrip('/') + '/' + name
        graph[full] = {
            'publish': {t for t, _ in node.get_publisher_names_and_types_by_node(name, ns)},
            'subscribe': {t for t, _ in node.get_subscriber_names_and_types_by_node(name, ns)},
            'reply': {s for s, _ in node.get_service_names_and_types_by_node(name, ns)},
            'request': {s for s, _ in node.get_client_names_and_types_by_node(name, ns)},
        }
    return graph


def read_policy(path: str | Path) -> dict[str, dict[str, set]]:
    """Return {fully qualified node: {publish, subscribe, reply, request: set}} of a policy file."""
    root = ET.parse(path).getroot()
    if root.tag != 'policy' or root.get('version') != '0.2.0':
        raise ValueError(f'{path}: not an SROS2 policy version 0.2.0')
    out = {}
    for enclave in root.iter('enclave'):
        for profile in enclave.iter('profile'):
            ns, node = profile.get('ns', '/'), profile.get('node')
            full = ns.rstrip('/') + '/' + node
            entry = out.setdefault(full, {k: set() for k in KINDS})
            if enclave.get('path') != enclave_path(full):
                raise ValueError(f'{path}: enclave {enclave.get("path")} of {full} is not {enclave_path(full)}')
            for group in profile:
                for kind in KINDS:
                    if group.get(kind) == 'ALLOW':
                        for item in group:
                            name = item.text.strip()
                            if name.startswith('~'):
                                name = full + name[1:]
                            elif not name.startswith('/'):
                                name = ns.rstrip('/') + '/' + name
                            entry[kind].add(name)
    return out


def restrict(policy: dict[str, dict[str, set]], robots: int) -> dict[str, dict[str, set]]:
    """The policy for robots 0..robots-1: drop nodes and names of other robots."""
    def present(name: str) -> bool:
        k = robot_of(name)
        return k is None or k < robots
    return {n: {kind: {x for x in names if present(x)} for kind, names in e.items()}
            for n, e in policy.items() if present(n)}


def compare(policy: dict, graph: dict) -> list[str]:
    """Differences between a (restricted) policy and a live graph; [] when they match exactly."""
    out = []
    for n in sorted(set(graph) - set(policy)):
        out.append(f'{n}: in the graph, no profile in the policy')
    for n in sorted(set(policy) - set(graph)):
        out.append(f'{n}: profile in the policy, node not in the graph')
    for n in sorted(set(policy) & set(graph)):
        for kind in KINDS:
            for x in sorted(graph[n][kind] - policy[n][kind]):
                out.append(f'{n}: {kind} {x} used but not granted (missing)')
            for x in sorted(policy[n][kind] - graph[n][kind]):
                out.append(f'{n}: {kind} {x} granted but not used (extra)')
    return out


def write_policy(graph: dict[str, dict[str, set]], path: str | Path) -> None:
    """Write the policy XML of a graph (one enclave per node, fully qualified names)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<!-- SROS2 access-control policy of the formation mission (5 robots, recorder on).',
             '     Generated by tooling/sros2_policy.py from the live graph, checked by tests/test_policy.py;',
             '     see the README section "Reliability / least privilege" for how to enforce it. -->',
             '<policy version="0.2.0">', '  <enclaves>']
    for node in sorted(graph):
        ns, _, name = node.rpartition('/')
        e = graph[node]
        lines += [f'    <enclave path="{enclave_path(node)}">', '      <profiles>',
                  f'        <profile ns="{ns or "/"}" node="{name}">']
        for kind, tag, item in (('publish', 'topics', 'topic'), ('subscribe', 'topics', 'topic'),
                                ('reply', 'services', 'service'), ('request', 'services', 'service')):
            if e[kind]:
                lines.append(f'          <{tag} {kind}="ALLOW">')
                lines += [f'            <{item}>{x}</{item}>' for x in sorted(e[kind])]
                lines.append(f'          </{tag}>')
        lines += ['        </profile>', '      </profiles>', '    </enclave>']
    lines += ['  </enclaves>', '</policy>', '']
    Path(path).write_text('\n'.join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    sub = ap.add_subparsers(dest='cmd', required=True)
    g = sub.add_parser('generate', help='write the policy of the running mission')
    g.add_argument('--out', required=True)
    g.add_argument('--expect', type=int, default=0, help='wait for this many nodes')
    c = sub.add_parser('check', help='compare the running mission with a policy')
    c.add_argument('--policy', required=True)
    c.add_argument('--robots', type=int, required=True)
    c.add_argument('--expect', type=int, default=0, help='wait for this many nodes')
    c.add_argument('--converge', type=float, default=20.0, help='re-read the graph this long while it differs [s]')
    args = ap.parse_args(argv)
    import rclpy
    rclpy.init()
    node = rclpy.create_node('sros2_policy_probe')
    try:
        graph = live_graph(node, expect=args.expect)
        if args.cmd == 'generate':
            write_policy(graph, args.out)
            print(f'{args.out}: {len(graph)} enclaves')
            return 0
        policy = restrict(read_policy(args.policy), args.robots)
        diff = compare(policy, graph)
        deadline = time.monotonic() + args.converge
        while diff and time.monotonic() < deadline:  # the graph converges (discovery, the recorder's 1 s scan)
            graph = live_graph(node, settle=2.0)
            diff = compare(policy, graph)
        print('\n'.join(diff) or f'policy matches the live graph exactly ({len(graph)} nodes)')
        return 1 if diff else 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
