#!/usr/bin/env python3
"""Soak benchmark (issue 8 "Load"): the whole mission driven round the 250 m loop for a sim duration.

    tooling/soak.py [--minutes 30] [--robots 5] [--results-dir results/soak] [--warmup-minutes 3]
    make soak [SOAK_MINUTES=30 ROBOTS=5]            # inside env.sh; not part of `make test`

Runs `ros2 launch formation_sim mission.launch.yaml scenario:=loop_250m laps:=true lockstep:=true
stop_on_collision:=false timeout:=<minutes*60> unmapped_boxes:=false` (the mission monitor's lap mode:
the leader drives the scenario's lap_goals, the loop's four corners, round and round until the sim
time-out; without the unmapped box, which closes the lap route, unless --keep-unmapped-boxes), and
every ~10 s of wall time reads VmRSS from /proc/<pid>/status of each node process of the launch
(the launcher's children, by PID, named by their `__ns`/`__node` remaps). At the end it reports per
node the RSS after the warm-up (median of the first 3 samples at sim time >= warm-up), at the end
(median of the last 3 samples while the mission still ran), the growth in % (goal: < 5 %), the
growth of the floor and of the peak RSS from the first to the last tenth of the samples (window_growth:
tells a leak from a working set that comes and goes) and the least-squares slope after the warm-up,
plus from summary.json the leader cycle p99, messages
dropped, laps, distance travelled and collisions. Writes <results-dir>/loop_250m/soak.json and
prints a Markdown table. Exit 0 if the mission ran to its duration and every node's growth is
below the goal, 1 otherwise (the table is printed either way).

The statistics (`rss_report`, `window_growth`, `progress_time`, `node_label`) are pure functions tested in
src/formation_sim/test/test_soak.py.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

GROWTH_GOAL_PCT = 5.0       # issue 8: memory flat after warm-up
EDGE_SAMPLES = 3            # samples whose median is the warm / end value
WINDOW_FRACTION = 0.1       # the first / last tenth of the post-warm-up samples: floor and peak growth
_PROGRESS = re.compile(r'\[mission\] t=\s*([0-9.]+) s')


# ----------------------------------------------------------------- pure logic (unit-tested)
def progress_time(line: str) -> float | None:
    """Return the sim time [s] of a mission monitor progress line, None for any other line."""
    m = _PROGRESS.search(line)
    return float(m.group(1)) if m else None


def node_label(argv: list[str]) -> str | None:
    """Return 'ns/name' (or 'name') of a node command line from its __ns/__node remaps, None if not a node."""
    name = ns = None
    for arg in argv:
        if arg.startswith('__node:='):
            name = arg.split(':=', 1)[1]
        elif arg.startswith('__ns:='):
            ns = arg.split(':=', 1)[1].strip('/')
    if name is None:
        return None
    return f'{ns}/{name}' if ns else name


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def rss_report(samples: list[dict], warmup_s: float, edge: int = EDGE_SAMPLES) -> dict[str, dict]:
    """Per node: RSS after warm-up and at the end [kB], growth [%], slope [kB per sim minute].

    samples: [{'sim_t': s, 'rss_kb': {node: kB}}] in time order, only those taken while the mission
    ran. The warm value is the median of the first `edge` samples at sim_t >= warmup_s that have the
    node, the end value the median of its last `edge` samples (at least one sample apart from the warm
    ones is needed, else growth is None); the slope is the least-squares fit over every post-warm-up
    sample. A node missing from some samples (restarted, or ended) is reported with its sample count.
    """
    post = [s for s in samples if s['sim_t'] is not None and s['sim_t'] >= warmup_s]
    nodes = sorted({n for s in samples for n in s['rss_kb']})
    out: dict[str, dict] = {}
    for node in nodes:
        pts = [(s['sim_t'], s['rss_kb'][node]) for s in post if node in s['rss_kb']]
        row = {'samples': len(pts), 'rss_warm_kb': None, 'rss_end_kb': None, 'rss_max_kb': None,
               'growth_pct': None, 'slope_kb_per_min': None, 'floor_growth_pct': None, 'peak_growth_pct': None}
        if len(pts) >= 2:
            k = max(1, min(edge, len(pts) // 2))
            warm = _median([r for _, r in pts[:k]])
            end = _median([r for _, r in pts[-k:]])
            ts = [t for t, _ in pts]
            mt = sum(ts) / len(ts)
            mr = sum(r for _, r in pts) / len(pts)
            var = sum((t - mt) ** 2 for t in ts)
            slope = sum((t - mt) * (r - mr) for t, r in pts) / var * 60.0 if var > 0 else 0.0
            row.update(rss_warm_kb=warm, rss_end_kb=end, rss_max_kb=max(r for _, r in pts),
                       growth_pct=100.0 * (end - warm) / warm if warm > 0 else None, slope_kb_per_min=slope)
            row.update(window_growth([r for _, r in pts]))
        out[node] = row
    return out


def window_growth(rss: list[float], fraction: float = WINDOW_FRACTION, least: int = EDGE_SAMPLES) -> dict:
    """Return the growth [%] of the minimum (floor) and of the maximum (peak) RSS from the first to the
    last window of ``rss`` (each ``fraction`` of the samples, at least ``least``, never overlapping).

    The end-point medians of rss_report read a working set that comes and goes (the global planner's
    replans, 136 <-> 160 MiB in session 11) as growth when the last samples fall on it: a leak raises
    the floor and the peak alike, a transient working set that was already there at the start neither,
    and one that appeared only later (new work) the peak alone. None when there are too few samples.
    """
    k = max(least, int(fraction * len(rss)))
    if len(rss) < 2 * k or k < 1:
        return {'floor_growth_pct': None, 'peak_growth_pct': None}
    first, last = rss[:k], rss[-k:]
    return {'floor_growth_pct': 100.0 * (min(last) - min(first)) / min(first) if min(first) > 0 else None,
            'peak_growth_pct': 100.0 * (max(last) - max(first)) / max(first) if max(first) > 0 else None}


# ----------------------------------------------------------------- process inspection (Linux /proc)
def children(pid: int) -> list[int]:
    """Return the direct children of pid (every thread's children file)."""
    out: list[int] = []
    try:
        for task in os.listdir(f'/proc/{pid}/task'):
            with open(f'/proc/{pid}/task/{task}/children') as f:
                out += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return out


def cmdline(pid: int) -> list[str]:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            return [a.decode(errors='replace') for a in f.read().split(b'\0') if a]
    except OSError:
        return []


def vm_rss_kb(pid: int) -> int | None:
    """Return VmRSS [kB] of pid, None if it is gone."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def node_processes(launcher: int) -> dict[str, int]:
    """Return {node label: pid} of the launcher's node processes (direct children, else grandchildren)."""
    found: dict[str, int] = {}
    frontier = children(launcher)
    for _ in range(3):  # a node may run under a wrapper (python -> exe); look a few levels down
        nxt: list[int] = []
        for pid in frontier:
            label = node_label(cmdline(pid))
            if label is not None:
                found.setdefault(label, pid)
            else:
                nxt += children(pid)
        frontier = nxt
    return found


# ----------------------------------------------------------------- the run
def fmt_kb(v) -> str:
    return '–' if v is None else f'{v / 1024:.1f}'


def table(report: dict[str, dict]) -> str:
    lines = ['| node | RSS after warm-up [MiB] | RSS at end [MiB] | growth [%] | floor / peak growth [%] '
             '| slope [kB/sim min] | samples |',
             '|---|---|---|---|---|---|---|']

    def pct(v) -> str:
        return '–' if v is None else f'{v:+.2f}'
    for node, r in report.items():
        s = '–' if r['slope_kb_per_min'] is None else f"{r['slope_kb_per_min']:+.1f}"
        lines.append(f"| {node} | {fmt_kb(r['rss_warm_kb'])} | {fmt_kb(r['rss_end_kb'])} | {pct(r['growth_pct'])} "
                     f"| {pct(r['floor_growth_pct'])} / {pct(r['peak_growth_pct'])} | {s} | {r['samples']} |")
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--minutes', type=float, default=30.0, help='mission duration [sim minutes] (default 30)')
    ap.add_argument('--robots', type=int, default=5)
    ap.add_argument('--scenario', default='loop_250m', help='a scenario whose monitor section has lap_goals')
    ap.add_argument('--results-dir', default='results/soak')
    ap.add_argument('--warmup-minutes', type=float, default=3.0, help='excluded from the growth [sim minutes]')
    ap.add_argument('--period', type=float, default=10.0, help='RSS sample period [wall s]')
    ap.add_argument('--wall-timeout', type=float, default=0.0,
                    help='mission wall-time limit [s]; 0 = 4 x the sim duration + 300 s')
    ap.add_argument('--no-record', action='store_true', help='without the MCAP recorder')
    ap.add_argument('--keep-unmapped-boxes', action='store_true',
                    help="keep the world's boxes that are not in the prior map (loop_250m: the box at (40, 45) "
                         'leaves 1 m each side of the corridor, the formation stands there and no lap closes)')
    ap.add_argument('--seed', type=int, default=0)
    a = ap.parse_args(argv)
    duration = 60.0 * a.minutes
    wall_timeout = a.wall_timeout or 4.0 * duration + 300.0
    out_dir = pathlib.Path(a.results_dir) / a.scenario
    out_dir.mkdir(parents=True, exist_ok=True)
    summary_path = out_dir / 'summary.json'
    for stale in (summary_path, out_dir / 'md_ekf_checkpoint.npz'):
        stale.unlink(missing_ok=True)  # a checkpoint of an earlier run is not a restart
    log_path = out_dir / 'soak_launch.log'
    cmd = ['ros2', 'launch', 'formation_sim', 'mission.launch.yaml', f'scenario:={a.scenario}',
           f'robots:={a.robots}', 'lockstep:=true', 'laps:=true', 'stop_on_collision:=false',
           f'timeout:={duration}', f'wall_timeout:={wall_timeout}', f'results_dir:={a.results_dir}',
           f'record:={"false" if a.no_record else "true"}', f'seed:={a.seed}', 'real_time_factor:=1.0',
           f'unmapped_boxes:={"true" if a.keep_unmapped_boxes else "false"}']
    print(f'[soak] {a.minutes:g} sim min, {a.robots} robots, ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}, '
          f'log {log_path}\n[soak] ' + ' '.join(cmd), flush=True)
    log = open(log_path, 'w')
    launcher = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    samples: list[dict] = []
    seen_pids: dict[str, set[int]] = {}
    sim_t: float | None = None
    running = True
    offset = 0
    t0 = time.monotonic()
    try:
        while launcher.poll() is None:
            with open(log_path, 'rb') as f:  # the monitor's progress lines give the sim time
                f.seek(offset)
                chunk = f.read()
            cut = chunk.rfind(b'\n') + 1
            offset += cut
            for line in chunk[:cut].decode(errors='replace').splitlines():
                t = progress_time(line)
                if t is not None:
                    sim_t = t
                if 'mission over:' in line or '[mission] summary' in line:
                    running = False
            procs = node_processes(launcher.pid)
            rss = {}
            for label, pid in procs.items():
                seen_pids.setdefault(label, set()).add(pid)
                v = vm_rss_kb(pid)
                if v is not None:
                    rss[label] = v
            if running and rss:
                samples.append({'wall_s': time.monotonic() - t0, 'sim_t': sim_t, 'rss_kb': rss})
                if len(samples) % 6 == 1:
                    total = sum(rss.values()) / 1024
                    print(f'[soak] wall {samples[-1]["wall_s"]:6.0f} s  sim {sim_t or 0:7.1f} s  '
                          f'{len(rss)} nodes  total RSS {total:.0f} MiB', flush=True)
            # sleep in small steps so that the end of the launch is noticed promptly
            deadline = time.monotonic() + a.period
            while time.monotonic() < deadline and launcher.poll() is None:
                time.sleep(0.5)
    except KeyboardInterrupt:
        print('[soak] interrupted: stopping the launch', flush=True)
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGINT)  # the launcher's own group; it stops its nodes
            try:
                launcher.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(launcher.pid, signal.SIGKILL)
                launcher.wait()
        time.sleep(1.0)
        for label, pids in seen_pids.items():  # nodes run in their own sessions: any left, by PID
            for pid in pids:
                if vm_rss_kb(pid) is not None and node_label(cmdline(pid)) == label:
                    print(f'[soak] {label} (pid {pid}) still alive: SIGKILL', flush=True)
                    os.kill(pid, signal.SIGKILL)
        log.close()
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    report = rss_report(samples, 60.0 * a.warmup_minutes)
    restarted = sorted(label for label, pids in seen_pids.items() if len(pids) > 1)
    laps = summary.get('laps') or {}
    result = {
        'scenario': a.scenario, 'robots': a.robots, 'requested_sim_minutes': a.minutes,
        'warmup_sim_minutes': a.warmup_minutes, 'sample_period_wall_s': a.period,
        'unmapped_boxes': a.keep_unmapped_boxes,
        'mission_time_s': summary.get('mission_time_s'), 'wall_time_s': summary.get('wall_time_s'),
        'outcome': summary.get('outcome'), 'collisions': summary.get('collisions'),
        'laps_completed': laps.get('laps_completed'), 'legs_completed': laps.get('legs_completed'),
        'leg_end_times_s': laps.get('leg_end_times_s'), 'current_goal': laps.get('current_goal'),
        'leader_path_m': summary.get('path_length_m'), 'leader_cycle_ms': summary.get('leader_cycle_ms'),
        'leader_compute_ms': summary.get('leader_compute_ms'), 'messages_dropped': summary.get('messages_dropped'),
        'sim_timing': summary.get('sim_timing'), 'replans': summary.get('replans'),
        'growth_goal_pct': GROWTH_GOAL_PCT, 'restarted_nodes': restarted,
        'nodes': report, 'samples': samples,
    }
    (out_dir / 'soak.json').write_text(json.dumps(result, indent=1))
    cycle = summary.get('leader_cycle_ms') or {}
    print(f'\n[soak] {out_dir / "soak.json"}: outcome {result["outcome"]}, sim {result["mission_time_s"] or 0:.0f} s '
          f'of {duration:.0f} s (wall {result["wall_time_s"] or 0:.0f} s), laps {result["laps_completed"]}, '
          f'leader path {result["leader_path_m"] or 0:.1f} m, collisions {result["collisions"]}, '
          f'leader cycle p99 {cycle.get("p99")} ms, messages dropped {result["messages_dropped"]}'
          + (f', restarted: {restarted}' if restarted else ''))
    print(table(report), flush=True)
    complete = result['outcome'] == 'duration_reached'
    flat = all(r['growth_pct'] is not None and r['growth_pct'] < GROWTH_GOAL_PCT for r in report.values())
    return 0 if complete and flat and report else 1


if __name__ == '__main__':
    sys.exit(main())
