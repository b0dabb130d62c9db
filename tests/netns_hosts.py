"""Two "hosts" on one machine for workspace tests: network namespaces joined by a veth pair.

``TwoHosts`` creates two network namespaces (``fm<pid>a`` / ``fm<pid>b``), a veth pair created
directly inside them (the host's namespace never holds an interface of ours), private addresses
10.231.<x>.1/24 and .2/24, loopback up, an optional random-drop iptables rule on each end's INPUT
(``-m statistic --mode random``: the packet crosses the link and is lost at the receiver, like a
lost radio frame; the sender's counters still count it) and an optional ``tbf`` rate limit on each
end's egress (the kernel here has no ``netem``). ``remove()`` deletes both namespaces, which takes
the veth pair, the qdiscs and the iptables rules with them: nothing on the host changes.

``write_profile()`` writes the per-host Fast DDS profile: UDPv4 only (no SHM: /dev/shm is shared
between network namespaces, so shared memory would bypass the link; data sharing off for the same
reason), the interface whitelist holding only the host's veth address, and unicast initial peers
with explicit ports (participant ids 0..n-1 of this host and of the peer) so that discovery sends
nothing to participant ports that do not exist.

Run as ``python tests/netns_hosts.py probe OUT.json DURATION TOPIC:TYPE[:QOS] ...`` it is a probe
node: it counts every message of the topics (serialized size, receive time, header stamp when the
type has one) and keeps the md_ekf diagnostics, then writes a JSON summary.
"""
from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field

SUBNET_PREFIX = '10.231'          # private, never routed: the pair is alone in its namespaces
TBF_BURST = '16kb'                # tbf bucket (bytes): >= the rate / HZ and a few MTU
TBF_LATENCY = '400ms'             # longest a packet may wait in the tbf queue before it is dropped
# Fast DDS well-known ports (RTPS spec 9.6.1.1): PB + DG * domain + d1 + PG * participant_id
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN, UNICAST_META_OFFSET = 7400, 250, 2, 10


def namespace_support() -> str | None:
    """Return None if network namespaces can be created here, else the reason they cannot."""
    if shutil.which('ip') is None:
        return 'iproute2 (`ip`) is not installed'
    if os.geteuid() != 0:
        return 'not root: creating network namespaces needs CAP_NET_ADMIN and CAP_SYS_ADMIN'
    probe = f'fm{os.getpid()}probe'
    res = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if res.returncode != 0:
        return f'`ip netns add` failed: {res.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


def _ns_run(ns: str, cmd: list[str], check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', 'netns', 'exec', ns, *cmd], capture_output=True, text=True, check=check)


def working_iptables(ns: str) -> str | None:
    """Return the first iptables binary that can add a statistic-match rule inside ``ns``, else None.

    Debian's ``iptables`` is the nft backend by default; both backends work on this kernel
    (6.18, checked), the nft one is tried first, then legacy.
    """
    for binary in ('iptables-nft', 'iptables-legacy', 'iptables'):
        if shutil.which(binary) is None:
            continue
        rule = ['-A', 'INPUT', '-i', 'lo', '-m', 'statistic', '--mode', 'random', '--probability', '0.5',
                '-j', 'ACCEPT']
        if _ns_run(ns, [binary, *rule], check=False).returncode == 0:
            _ns_run(ns, [binary, '-D', *rule[1:]], check=False)
            return binary
    return None


def install_iptables(timeout: float = 240.0) -> str:
    """Install Debian's iptables with apt-get; return '' on success or the reason it failed."""
    if shutil.which('apt-get') is None:
        return 'no apt-get to install iptables'
    env = dict(os.environ, DEBIAN_FRONTEND='noninteractive')
    cmd = ['apt-get', 'install', '-y', '--no-install-recommends', 'iptables']
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
        if res.returncode != 0:   # stale package lists: update once and retry
            subprocess.run(['apt-get', 'update'], capture_output=True, env=env, timeout=timeout)
            res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f'apt-get install iptables timed out after {timeout:.0f} s'
    if res.returncode != 0:
        return 'apt-get install iptables failed: ' + (res.stderr.strip().splitlines() or ['?'])[-1]
    return ''


@dataclass
class Host:
    """One end of the link: a namespace, its veth end and address."""

    ns: str
    veth: str
    address: str

    def prefix(self) -> list[str]:
        """Command prefix that runs a program inside this host's namespace."""
        return ['ip', 'netns', 'exec', self.ns]

    def counters(self) -> dict[str, int]:
        """Return the veth end's byte and packet counters (``ip -s -j link``)."""
        out = _ns_run(self.ns, ['ip', '-s', '-j', 'link', 'show', 'dev', self.veth]).stdout
        stats = json.loads(out)[0]['stats64']
        return {'rx_bytes': stats['rx']['bytes'], 'rx_packets': stats['rx']['packets'],
                'tx_bytes': stats['tx']['bytes'], 'tx_packets': stats['tx']['packets']}

    def dropped_by_iptables(self, iptables: str) -> int:
        """Packets the random-drop rule on this end's INPUT has dropped so far."""
        out = _ns_run(self.ns, [iptables, '-L', 'INPUT', '-v', '-n', '-x'], check=False).stdout
        return sum(int(line.split()[0]) for line in out.splitlines()
                   if 'statistic' in line and 'DROP' in line)


@dataclass
class TwoHosts:
    """Two namespaces ``a`` and ``b`` joined by a veth pair; see the module docstring."""

    tag: str = field(default_factory=lambda: f'fm{os.getpid()}')
    subnet: int = field(default_factory=lambda: 1 + os.getpid() % 250)
    a: Host = field(init=False)
    b: Host = field(init=False)
    iptables: str | None = None

    def __post_init__(self) -> None:
        net = f'{SUBNET_PREFIX}.{self.subnet}'
        self.a = Host(f'{self.tag}a', f'{self.tag}va', f'{net}.1')
        self.b = Host(f'{self.tag}b', f'{self.tag}vb', f'{net}.2')

    def create(self) -> None:
        """Create the namespaces, the veth pair inside them, addresses and links up."""
        try:
            for host in (self.a, self.b):
                subprocess.run(['ip', 'netns', 'add', host.ns], check=True, capture_output=True, text=True)
            subprocess.run(['ip', 'link', 'add', self.a.veth, 'netns', self.a.ns, 'type', 'veth',
                            'peer', 'name', self.b.veth, 'netns', self.b.ns],
                           check=True, capture_output=True, text=True)
            for host in (self.a, self.b):
                subprocess.run(['ip', '-n', host.ns, 'addr', 'add', f'{host.address}/24', 'dev', host.veth],
                               check=True, capture_output=True, text=True)
                for dev in ('lo', host.veth):
                    subprocess.run(['ip', '-n', host.ns, 'link', 'set', dev, 'up'],
                                   check=True, capture_output=True, text=True)
        except subprocess.CalledProcessError as err:
            self.remove()
            raise RuntimeError(f'{" ".join(err.cmd)}: {err.stderr.strip()}') from err

    def wait_up(self, timeout: float = 10.0) -> bool:
        """Wait until both veth ends are operationally UP (Fast DDS skips an interface that is not)."""
        deadline = time.monotonic() + timeout
        while True:
            states = []
            for host in (self.a, self.b):
                out = _ns_run(host.ns, ['ip', '-j', 'link', 'show', 'dev', host.veth], check=False).stdout
                states.append(json.loads(out)[0].get('operstate') if out.strip() else None)
            if all(s == 'UP' for s in states):
                return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.1)

    def limit_rate(self, rate: str) -> None:
        """Shape each end's egress to ``rate`` (tc syntax, e.g. '2mbit') with a tbf qdisc."""
        for host in (self.a, self.b):
            subprocess.run(['tc', '-n', host.ns, 'qdisc', 'replace', 'dev', host.veth, 'root', 'tbf',
                            'rate', rate, 'burst', TBF_BURST, 'latency', TBF_LATENCY],
                           check=True, capture_output=True, text=True)

    def drop_randomly(self, iptables: str, probability: float) -> None:
        """Drop each packet arriving over the link with ``probability``, on both ends."""
        self.iptables = iptables
        for host in (self.a, self.b):
            _ns_run(host.ns, [iptables, '-A', 'INPUT', '-i', host.veth, '-m', 'statistic', '--mode', 'random',
                              '--probability', f'{probability}', '-j', 'DROP'])

    def qdisc(self, host: Host) -> str:
        """The qdisc line of a host's veth end (to check the shaping is in place)."""
        return subprocess.run(['tc', '-n', host.ns, 'qdisc', 'show', 'dev', host.veth],
                              capture_output=True, text=True).stdout.strip()

    def remove(self) -> None:
        """Delete both namespaces (the veth pair, qdiscs and iptables rules go with them)."""
        existing = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        names = {line.split()[0] for line in existing.splitlines() if line.strip()}
        for host in (self.a, self.b):
            if host.ns in names:
                subprocess.run(['ip', 'netns', 'del', host.ns], capture_output=True)

    def exists(self) -> bool:
        existing = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
        return any(line.split()[0] in (self.a.ns, self.b.ns) for line in existing.splitlines() if line.strip())


def unicast_port(domain: int, participant_id: int) -> int:
    """Fast DDS metatraffic unicast port of a participant (RTPS 2.x well-known ports)."""
    return PORT_BASE + DOMAIN_GAIN * domain + UNICAST_META_OFFSET + PARTICIPANT_GAIN * participant_id


def _locator(address: str, port: int | None = None) -> str:
    port_xml = f'<port>{port}</port>' if port is not None else ''
    return f'<locator><udpv4><address>{address}</address>{port_xml}</udpv4></locator>'


def write_profile(path: pathlib.Path, own: str, peer: str, domain: int, own_participants: int,
                  peer_participants: int, announce_period: float = 1.0) -> pathlib.Path:
    """Write the Fast DDS profile of one host (see the module docstring) and return its path.

    ``own_participants`` / ``peer_participants``: how many DDS participants (processes) run on
    this host / the peer, plus a margin; discovery announces to exactly those ports.
    """
    peers = [_locator(own, unicast_port(domain, i)) for i in range(own_participants)]
    peers += [_locator(peer, unicast_port(domain, i)) for i in range(peer_participants)]
    sec = int(announce_period)
    nsec = int(round((announce_period - sec) * 1e9))
    no_sharing = '<qos><data_sharing><kind>OFF</kind></data_sharing></qos>'
    newline = '\n              '
    xml = f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- Generated by tests/netns_hosts.py: one host of the two-namespace test (UDPv4 over the veth only). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>formation_netns_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>{own}</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="formation_netns_host" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>formation_netns_udp</transport_id></userTransports>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>{sec}</sec><nanosec>{nsec}</nanosec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>{_locator(own)}</metatrafficUnicastLocatorList>
          <initialPeersList>
              {newline.join(peers)}
          </initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>{_locator(own)}</defaultUnicastLocatorList>
      </rtps>
    </participant>
    <data_writer profile_name="formation_netns_writer" is_default_profile="true">{no_sharing}</data_writer>
    <data_reader profile_name="formation_netns_reader" is_default_profile="true">{no_sharing}</data_reader>
  </profiles>
</dds>
"""
    path.write_text(xml)
    return path


def host_env(base: dict[str, str], profile: pathlib.Path) -> dict[str, str]:
    """Return ``base`` with the host's Fast DDS profile."""
    env = dict(base)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = str(profile)
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    env.pop('ROS_STATIC_PEERS', None)
    return env


# ---------------------------------------------------------------- probe node
def _probe(out: pathlib.Path, duration: float, specs: list[str]) -> None:
    """Count messages of the given topics for ``duration`` wall seconds; write a JSON summary."""
    import importlib
    import signal

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.serialization import deserialize_message

    rclpy.init()
    node = rclpy.create_node(f'_netns_probe_{os.getpid()}')
    stats: dict[str, dict] = {}
    diagnostics: list[dict] = []
    t0 = time.monotonic()

    def make_cb(topic: str, msg_type, wants_stamp: bool):
        def cb(raw: bytes) -> None:
            entry = stats[topic]
            entry['count'] += 1
            entry['bytes'] += len(raw)
            entry['wall'].append(round(time.monotonic() - t0, 3))
            if wants_stamp or topic == '/diagnostics':
                msg = deserialize_message(raw, msg_type)
                if topic == '/diagnostics':
                    for st in msg.status:
                        if st.name.startswith('md_ekf'):
                            diagnostics.append({'t': round(time.monotonic() - t0, 3), 'message': st.message,
                                                'values': {kv.key: kv.value for kv in st.values}})
                else:
                    stamp = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
                    entry['stamps'].append(stamp.sec + stamp.nanosec * 1e-9)
                    if hasattr(msg, 'pose') and hasattr(msg.pose, 'pose'):   # odometry: path length
                        xy = (msg.pose.pose.position.x, msg.pose.pose.position.y)
                        last = entry.setdefault('last_xy', xy)
                        step = ((xy[0] - last[0]) ** 2 + (xy[1] - last[1]) ** 2) ** 0.5
                        if step > 0.05:
                            entry['path_m'] = entry.get('path_m', 0.0) + step
                            entry['last_xy'] = xy
        return cb

    for spec in specs:
        topic, type_name, *rest = spec.split(':')
        qos_name = rest[0] if rest else 'reliable'
        pkg, _, name = type_name.split('/')
        msg_type = getattr(importlib.import_module(f'{pkg}.msg'), name)
        qos = (qos_profile_sensor_data if qos_name == 'sensor'
               else QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        wants_stamp = hasattr(msg_type, 'get_fields_and_field_types') and (
            'header' in msg_type.get_fields_and_field_types() or 'clock' in msg_type.get_fields_and_field_types())
        stats[topic] = {'type': type_name, 'count': 0, 'bytes': 0, 'wall': [], 'stamps': []}
        node.create_subscription(msg_type, topic, make_cb(topic, msg_type, wants_stamp), qos, raw=True)

    stop = {'flag': False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))

    def dump() -> None:
        tmp = out.with_suffix('.tmp')
        tmp.write_text(json.dumps({'duration': time.monotonic() - t0, 'topics': stats,
                                   'md_ekf_diagnostics': diagnostics}))
        tmp.replace(out)

    last_dump = time.monotonic()
    while not stop['flag'] and time.monotonic() - t0 < duration:
        rclpy.spin_once(node, timeout_sec=0.1)
        if time.monotonic() - last_dump > 2.0:
            dump()
            last_dump = time.monotonic()
    dump()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    if len(sys.argv) >= 4 and sys.argv[1] == 'probe':
        _probe(pathlib.Path(sys.argv[2]), float(sys.argv[3]), sys.argv[4:])
    else:
        sys.exit('usage: netns_hosts.py probe OUT.json DURATION TOPIC:TYPE[:sensor|reliable] ...')
