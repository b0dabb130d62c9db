"""The Foxglove live view as a process: loopback-only server, channels with ros2msg schemas, CDR data.

A talker publishes std_msgs/String on /chatter; `ros2 run formation_sim live_view -p port:=0`
serves it. A minimal WebSocket client (RFC 6455, stdlib only) speaks the Foxglove WebSocket
protocol: serverInfo, advertise (the /chatter channel with schema std_msgs/String, ros2msg),
subscribe, and binary message-data frames whose payload deserializes to the talker's strings.
"""
from __future__ import annotations

import base64
import json
import os
import re
import socket
import struct
import sys
import time

from conftest import ROOT, wait_for

ROS2 = str(ROOT / 'tooling' / 'bin' / 'ros2')
SUBPROTOCOLS = 'foxglove.sdk.v1, foxglove.websocket.v1'


class WebSocket:
    """The client side of RFC 6455, enough for text/binary frames from a server."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(('127.0.0.1', port), timeout=10.0)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                           f'Sec-WebSocket-Protocol: {SUBPROTOCOLS}\r\n\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            chunk = self.sock.recv(1)
            assert chunk, 'connection closed during the handshake'
            head += chunk
        assert head.startswith(b'HTTP/1.1 101'), head

    def _read(self, n: int) -> bytes:
        data = b''
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            assert chunk, 'connection closed'
            data += chunk
        return data

    def receive(self) -> tuple[int, bytes]:
        """Return (opcode, payload) of the next frame (servers do not mask)."""
        b0, b1 = self._read(2)
        length = b1 & 0x7F
        if length == 126:
            length = struct.unpack('>H', self._read(2))[0]
        elif length == 127:
            length = struct.unpack('>Q', self._read(8))[0]
        return b0 & 0x0F, self._read(length)

    def send_text(self, text: str) -> None:
        payload, mask = text.encode(), os.urandom(4)
        header = bytes([0x81]) + (bytes([0x80 | len(payload)]) if len(payload) < 126
                                  else bytes([0x80 | 126]) + struct.pack('>H', len(payload)))
        self.sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


def listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses with a TCP socket listening on port (from /proc/net/tcp)."""
    out = set()
    for line in open('/proc/net/tcp').read().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(':')
        if int(p, 16) == port and state == '0A':
            out.add(socket.inet_ntoa(struct.pack('<I', int(addr, 16))))
    return out


def test_live_view_serves_topics_on_loopback(spawn):
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    spawn([sys.executable, str(ROOT / 'tests' / 'fixtures' / 'talker.py')], name='talker')
    view = spawn([ROS2, 'run', 'formation_sim', 'live_view', '--ros-args', '-p', 'port:=0'], name='live_view')
    port = []

    def started() -> bool:
        found = re.search(r'live_view: ws://127\.0\.0\.1:(\d+)', view.log_path.read_text())
        if found:
            port.append(int(found.group(1)))
        return bool(found) or view.poll() is not None

    assert wait_for(started, 30.0) and port, view.log_path.read_text()
    assert listening_addresses(port[0]) == {'127.0.0.1'}
    ws = WebSocket(port[0])
    channel = None
    for _ in range(200):  # serverInfo, then advertise messages as topics are discovered (1 s period)
        opcode, payload = ws.receive()
        if opcode != 1:
            continue
        msg = json.loads(payload)
        if msg.get('op') == 'advertise':
            for ch in msg['channels']:
                if ch['topic'] == '/chatter':
                    channel = ch
        if channel:
            break
    assert channel, 'no /chatter channel advertised'
    assert channel['schemaName'] == 'std_msgs/String' and channel['encoding'] == 'cdr'
    assert channel['schemaEncoding'] == 'ros2msg' and 'string data' in channel['schema']
    ws.send_text(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 7, 'channelId': channel['id']}]}))
    texts = []
    while len(texts) < 3:
        opcode, payload = ws.receive()
        if opcode == 2 and payload[0] == 0x01:  # message data: op, subscription id, log time, CDR
            sub_id, _log_time = struct.unpack('<IQ', payload[1:13])
            assert sub_id == 7
            texts.append(deserialize_message(payload[13:], String).data)
    numbers = [int(t.split()[-1]) for t in texts]
    assert all(t.startswith('hello ') for t in texts) and numbers == sorted(numbers), texts


def test_live_view_rejects_a_bad_host(ros_env):
    from conftest import run
    result = run([ROS2, 'run', 'formation_sim', 'live_view', '--ros-args', '-p', 'host:=localhost.example'],
                 ros_env, timeout=30)
    assert result.returncode == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and 'host must be an IP address' in lines[0], result.stderr


def test_recorder_writes_an_mcap_foxglove_opens(spawn, tmp_path):
    """The recorder (same topic tap) writes /chatter with its ros2msg schema; the file reads back."""
    import signal

    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    out = tmp_path / 'rec.mcap'
    spawn([sys.executable, str(ROOT / 'tests' / 'fixtures' / 'talker.py')], name='talker')
    rec = spawn([ROS2, 'run', 'formation_sim', 'recorder', '--ros-args', '-p', f'output:={out}'], name='recorder')
    assert wait_for(out.is_file, 30.0), rec.log_path.read_text()
    time.sleep(6.0)  # discovery (1 s period) + a few 5 Hz messages; the writer buffers until finish()
    os.killpg(rec.pid, signal.SIGINT)
    assert rec.wait(timeout=15) == 0, rec.log_path.read_text()
    with open(out, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        chatter = [c for c in summary.channels.values() if c.topic == '/chatter']
        assert len(chatter) == 1 and chatter[0].message_encoding == 'cdr'
        schema = summary.schemas[chatter[0].schema_id]
        assert schema.name == 'std_msgs/String' and schema.encoding == 'ros2msg'
        texts = [deserialize_message(m.data, String).data for _, _, m in reader.iter_messages(topics=['/chatter'])]
    assert len(texts) >= 2 and all(t.startswith('hello ') for t in texts), texts
