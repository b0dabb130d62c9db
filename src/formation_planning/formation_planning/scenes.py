"""Paper scenes (Fig. 3, Fig. 4) built from formation_sim's shipped worlds and prior maps (data only)."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from formation_localization.core.features import LINE, FeatureSet, load_map_npz

from formation_planning.core.global_planner import PlanResult, plan_on_map
from formation_planning.core.local_planner import LocalParams, LocalPlanner, LocalResult
from formation_planning.core.risk_map import RiskMap, compute_risk_map

FIG3_RESOLUTION = 0.17  # [m] global cell size that reproduces Fig. 3 (README)
FIG3_FOOTPRINT = 0.5  # [m]
FIG3_SAMPLES = 1000
WALL_COV = np.diag([0.01 ** 2, 0.002 ** 2])  # fused wall uncertainty [m^2, rad^2]
FORMATION = np.array([[0.0, 0.0, 0.0], [-1.3, 0.75, 0.0], [-1.3, -0.75, 0.0]])  # leader-centric poses [m, rad]


def sim_share() -> Path:
    """Return formation_sim's data directory (installed share, else the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory  # noqa: PLC0415
        p = Path(get_package_share_directory('formation_sim'))
        if (p / 'worlds').is_dir() and (p / 'maps').is_dir():
            return p
    except Exception:  # noqa: BLE001 - not installed / no ament index: use the repo
        pass
    return Path(os.environ.get('FORMATION_ROOT', Path(__file__).resolve().parents[3])) / 'src' / 'formation_sim'


def load_world(name: str) -> tuple[dict, RiskMap]:
    """Return (world yaml, sampled risk map of its prior map) at the Fig. 3 planner settings."""
    share = sim_share()
    world = yaml.safe_load((share / 'worlds' / f'{name}.yaml').read_text())
    stochastic_map, _, _ = load_map_npz(str(share / 'maps' / f'{name}.npz'))
    return world, compute_risk_map(stochastic_map, FIG3_RESOLUTION, FIG3_SAMPLES, seed=0)


def world_start_goal(world: dict) -> tuple[tuple[float, float], tuple[float, float]]:
    """Return the world's start and goal [m]."""
    return (float(world['start']['x']), float(world['start']['y'])), tuple(float(v) for v in world['goal'])


def segment_lines(segments: list[tuple[float, float, float, float]], cov: np.ndarray = WALL_COV) -> FeatureSet:
    """Return LINE features (rho, alpha, endpoints) for segments [(x0, y0, x1, y1)]."""
    params = []
    for x0, y0, x1, y1 in segments:
        a = np.arctan2(x1 - x0, -(y1 - y0))
        rho = x0 * np.cos(a) + y0 * np.sin(a)
        if rho < 0:
            rho, a = -rho, a + np.pi
        params.append([rho, np.arctan2(np.sin(a), np.cos(a))])
    n = len(segments)
    return FeatureSet(np.full(n, LINE), np.array(params).reshape(n, 2), np.tile(cov, (n, 1, 1)),
                      np.array(segments, float).reshape(n, 4))


def world_segments(world: dict, door_open: bool) -> list[tuple[float, float, float, float]]:
    """Return the world's wall segments (polylines only) plus the doors when closed."""
    segs = []
    for w in world.get('walls', []):
        pts = w.get('polyline')
        if pts:
            segs += [(*pts[i], *pts[i + 1]) for i in range(len(pts) - 1)]
    if not door_open:
        segs += [(*d['segment'][0], *d['segment'][1]) for d in world.get('doors', [])]
    return segs


def clip_segments(segs: list, xmin: float, xmax: float) -> list:
    """Return segments clipped to xmin <= x <= xmax (the part the formation sees)."""
    out = []
    for x0, y0, x1, y1 in segs:
        if x0 == x1:
            if xmin <= x0 <= xmax:
                out.append((x0, y0, x1, y1))
            continue
        t0, t1 = sorted(((xmin - x0) / (x1 - x0), (xmax - x0) / (x1 - x0)))
        t0, t1 = max(t0, 0.0), min(t1, 1.0)
        if t1 > t0:
            out.append((x0 + t0 * (x1 - x0), y0 + t0 * (y1 - y0), x0 + t1 * (x1 - x0), y0 + t1 * (y1 - y0)))
    return out


@dataclass
class Fig4:
    """Fig. 4 scene: global plan, local planner after the update, fused features (leader frame)."""

    world: dict
    risk_map: RiskMap
    global_plan: PlanResult
    planner: LocalPlanner
    result: LocalResult
    leader: np.ndarray
    features: FeatureSet


def fig4_scene(door_open: bool = True, seen_xmin: float = 6.5, params: LocalParams | None = None,
               far_wall: bool = True) -> Fig4:
    """Return the Fig. 4 local replanning scene on office_door_opens.

    The leader stands at the door trigger (10, 0) facing east; the door (x 8..9.4, closed in the
    prior map) opened behind it. The fused view holds the walls the formation sees (x >= seen_xmin:
    the followers at x ~ 8.7 see the north corridor's far wall through the door down to x ~ 6.5
    with their 240 deg Hokuyo), without the door when it is open. far_wall = False drops the north
    corridor's far wall (y = 4.5) from the view: no free-space evidence through the door.
    """
    world, rm = load_world('office_door_opens')
    start, goal = world_start_goal(world)
    plan = plan_on_map(rm.risk, rm.grid, start, goal, FIG3_FOOTPRINT, 'exact', counts=rm.counts)
    leader = np.array([10.0, 0.0, 0.0])
    segs = clip_segments(world_segments(world, door_open), seen_xmin, leader[0] + 8.0)
    if not far_wall:
        segs = [sg for sg in segs if not (sg[1] == sg[3] == 4.5)]
    local = [(x0 - leader[0], y0 - leader[1], x1 - leader[0], y1 - leader[1]) for x0, y0, x1, y1 in segs]
    features = segment_lines(local)
    lp = LocalPlanner(params or LocalParams())
    lp.set_prior(rm.risk, rm.grid)
    lp.set_global_path(plan.xy)
    cov = np.zeros((9, 9))
    cov[3:, 3:] = np.diag([0.05, 0.05, 0.02] * 2) ** 2
    result = lp.update(leader, features, FORMATION, cov)
    return Fig4(world, rm, plan, lp, result, leader, features)


def clip_box(segs: list, xmin: float, xmax: float, ymin: float, ymax: float) -> list:
    """Return the parts of segments inside the box (Liang-Barsky)."""
    out = []
    for x0, y0, x1, y1 in segs:
        dx, dy = x1 - x0, y1 - y0
        t0, t1 = 0.0, 1.0
        for p, q in ((-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)):
            if p == 0:
                if q < 0:
                    t0, t1 = 1.0, 0.0
                continue
            t = q / p
            if p < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
        if t1 > t0:
            out.append((x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy))
    return out


@dataclass
class Fig3f:
    """Fig. 3f dead-end scene: global plan through the door, local planner after seeing it closed."""

    world: dict
    risk_map: RiskMap
    global_plan: PlanResult
    planner: LocalPlanner
    result: LocalResult
    leader: np.ndarray


def fig3f_scene(leader_y: float = -9.0, door_closed: bool = True, params: LocalParams | None = None) -> Fig3f:
    """Return the door_risky scene (office_door_closed, fixed threshold 0.1): the door seen closed.

    The global path (0.17 m cells, 0.5 m footprint, threshold 0.1) runs down corridor C
    (x 22.5..25.5) through the door (23.3..24.7, -14) that the prior map shows open. The leader
    stands in corridor C at (24, leader_y) facing south, the followers 1.3 m behind; the fused view
    holds corridor C's walls and the door line at y = -14 (closed, or only its jambs if open).
    """
    world, rm = load_world('office_door_closed')
    start, goal = world_start_goal(world)
    plan = plan_on_map(rm.risk, rm.grid, start, goal, FIG3_FOOTPRINT, 'fixed', 0.1)
    leader = np.array([24.0, leader_y, -0.5 * np.pi])
    segs = world_segments(world, door_open=not door_closed)
    segs = clip_box(segs, 22.4, 25.6, -14.1, leader_y + 6.0)
    c, s = np.cos(leader[2]), np.sin(leader[2])

    def to_leader(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - leader[0], y - leader[1]
        return c * dx + s * dy, -s * dx + c * dy

    local = [(*to_leader(x0, y0), *to_leader(x1, y1)) for x0, y0, x1, y1 in segs]
    lp = LocalPlanner(params or LocalParams())
    lp.set_prior(rm.risk, rm.grid)
    lp.set_global_path(plan.xy)
    cov = np.zeros((9, 9))
    cov[3:, 3:] = np.diag([0.05, 0.05, 0.02] * 2) ** 2
    result = lp.update(leader, segment_lines(local), FORMATION, cov)
    return Fig3f(world, rm, plan, lp, result, leader)
