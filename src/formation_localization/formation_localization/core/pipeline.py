"""The leader's cycle without ROS: gather, predict, associate, update, fuse (paper Algorithm 1).

Observations of all robots taken at the same scan time are gathered in a
small window keyed by stamp; a batch is processed once every robot has
reported or when its deadline has passed (missing robots are skipped and
reported). Odometry poses are kept per robot; the increment since the last
cycle (at the scan stamp) drives the prediction. Every input is validated
first (core.validation); a rejected input is counted by reason and changes
nothing.
"""
from __future__ import annotations

import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from formation_control.core import formation_model as fm
from formation_localization.core.association import Observations, associate, stack_observations
from formation_localization.core.features import FeatureSet, StochasticMap
from formation_localization.core.filters import FormationFilter, Pairings, UpdateResult
from formation_localization.core.fusion import FusedView, fuse_features
from formation_localization.core.validation import InputError, check_robot, check_stamp, checked_map

ODOM_HISTORY = 200  # odometry poses kept per robot [1]


@dataclass
class PipelineConfig:
    """Parameters of the leader's cycle."""

    robot_ids: list[str]
    filter_name: str = 'md_ekf'
    initial_state: np.ndarray | None = None  # x_R (3m,)
    initial_sigma: tuple[float, float, float] = (0.1, 0.1, 0.05)  # [m, m, rad]
    odom_sigma_fixed: tuple[float, float, float] = (0.005, 0.005, 0.003)  # per cycle floor [m, m, rad]
    odom_sigma_rate: tuple[float, float, float] = (0.05, 0.03, 0.05)  # per metre / radian travelled [1]
    ic_probability: float = 0.99
    jc_probability: float = 0.99
    gather_window: float = 0.15  # observations within this of the batch stamp belong to it [s]
    gather_deadline: float = 0.3  # process a batch this long after its first arrival [s]
    max_future: float = 0.5  # [s]


@dataclass
class CycleResult:
    """Outcome of one cycle."""

    stamp: float
    update: UpdateResult
    matched: int
    observations: int
    missing_robots: list[str]
    fused: FusedView
    timings_ms: dict = field(default_factory=dict)


class LeaderPipeline:
    """Validated inputs in, filter cycles out."""

    def __init__(self, config: PipelineConfig) -> None:
        if not config.robot_ids or len(set(config.robot_ids)) != len(config.robot_ids):
            raise ValueError('robots must be a non-empty list of distinct ids')
        self.config = config
        m = len(config.robot_ids)
        x0 = np.zeros(3 * m) if config.initial_state is None else np.asarray(config.initial_state, dtype=float)
        if x0.shape != (3 * m,) or not np.all(np.isfinite(x0)):
            raise ValueError(f'initial state must have {3 * m} finite entries')
        self.x0 = x0
        self.p0 = np.diag(np.tile(np.square(config.initial_sigma), m))
        self.filter: FormationFilter | None = None
        self.map: StochasticMap | None = None
        self.rejected: Counter = Counter()
        self.last_update: float | None = None
        self._odom: list[deque] = [deque(maxlen=ODOM_HISTORY) for _ in range(m)]
        self._odom_at_cycle: list[np.ndarray | None] = [None] * m
        self._batches: dict[float, dict] = {}
        self.last_result: CycleResult | None = None

    # ---------------------------------------------------------------- inputs

    def reject(self, reason: str) -> str:
        """Count a rejection and return its reason."""
        self.rejected[reason] += 1
        return reason

    def set_map(self, stochastic_map: StochasticMap) -> str:
        """Install the a-priori map; return '' or the rejection reason."""
        try:
            checked_map(stochastic_map)
        except InputError as exc:
            return self.reject(exc.reason)
        self.map = stochastic_map
        if self.filter is None:
            self.filter = FormationFilter(self.config.filter_name, self.x0, self.p0, stochastic_map)
        else:
            self.filter.set_map(stochastic_map)
        return ''

    def add_odometry(self, robot_id: str, stamp: float, pose: np.ndarray, now: float | None = None) -> str:
        """Store an odometry pose [x, y, yaw] in the robot's odom frame; return '' or the reason."""
        try:
            i = check_robot(robot_id, self.config.robot_ids)
            check_stamp(stamp, None, now, self.config.max_future)
            pose = np.asarray(pose, dtype=float).reshape(3)
            if not np.all(np.isfinite(pose)):
                raise InputError('non_finite', 'odometry')
            hist = self._odom[i]
            if hist and stamp <= hist[-1][0]:
                raise InputError('stamp_old', 'odometry not newer than the previous one')
        except InputError as exc:
            return self.reject(exc.reason)
        hist.append((stamp, pose))
        return ''

    def add_observations(self, robot_id: str, stamp: float, features: FeatureSet, now: float | None = None) -> str:
        """Queue one robot's (validated) features of one scan; return '' or the reason."""
        try:
            i = check_robot(robot_id, self.config.robot_ids)
            check_stamp(stamp, self.last_update, now, self.config.max_future)
        except InputError as exc:
            return self.reject(exc.reason)
        key = None
        for k in self._batches:
            if abs(k - stamp) <= self.config.gather_window:
                key = k
                break
        if key is None:
            key = stamp
            self._batches[key] = {'first': time.monotonic() if now is None else now, 'obs': {}}
        self._batches[key]['obs'][i] = features
        return ''

    # ---------------------------------------------------------------- cycle

    def ready_batches(self, now: float | None = None) -> list[float]:
        """Return batch stamps that are complete or past their deadline, oldest first."""
        t = time.monotonic() if now is None else now
        m = len(self.config.robot_ids)
        return sorted(k for k, b in self._batches.items()
                      if len(b['obs']) == m or t - b['first'] >= self.config.gather_deadline)

    def _odom_at(self, i: int, stamp: float) -> np.ndarray | None:
        hist = self._odom[i]
        best = None
        for s, pose in hist:
            if s <= stamp + 1e-9:
                best = pose
            else:
                break
        return best if best is not None else (hist[0][1] if hist else None)

    def _increments(self, stamp: float) -> tuple[np.ndarray, np.ndarray]:
        m = len(self.config.robot_ids)
        u = np.zeros((m, 3))
        cov = np.zeros((m, 3, 3))
        for i in range(m):
            now_pose = self._odom_at(i, stamp)
            prev = self._odom_at_cycle[i]
            if now_pose is not None and prev is not None:
                u[i] = fm.odometry_increment(prev, now_pose)
            if now_pose is not None:
                self._odom_at_cycle[i] = now_pose
            travel = np.array([abs(u[i, 0]) + abs(u[i, 1]), abs(u[i, 0]) + abs(u[i, 1]), abs(u[i, 2])])
            sig = np.asarray(self.config.odom_sigma_fixed) + np.asarray(self.config.odom_sigma_rate) * travel
            cov[i] = np.diag(sig ** 2)
        return u, cov

    def process(self, stamp: float) -> CycleResult | None:
        """Run one cycle on the batch keyed ``stamp``; None if no map yet."""
        batch = self._batches.pop(stamp)
        for k in [k for k in self._batches if k < stamp]:  # older batches can no longer be used
            self._batches.pop(k)
            self.reject('stamp_old')
        if self.filter is None or self.map is None:
            return None
        times = {}
        t0 = time.perf_counter()
        m = len(self.config.robot_ids)
        per_robot = [batch['obs'].get(i) for i in range(m)]
        missing = [self.config.robot_ids[i] for i in range(m) if i not in batch['obs']]
        obs: Observations = stack_observations(per_robot)
        times['gather'] = 1e3 * (time.perf_counter() - t0)
        t1 = time.perf_counter()
        u, cov = self._increments(stamp)
        pred = self.filter.predict(u, cov)
        times['predict'] = 1e3 * (time.perf_counter() - t1)
        t2 = time.perf_counter()
        assoc = associate(self.filter.x, self.filter.p, self.map, obs,
                          self.config.ic_probability, self.config.jc_probability)
        times['associate'] = 1e3 * (time.perf_counter() - t2)
        t3 = time.perf_counter()
        result = self.filter.update(Pairings.from_association(obs, assoc.pairing)) if pred.ok else pred
        times['update'] = 1e3 * (time.perf_counter() - t3)
        if not result.ok:
            self.reject('filter_failure')
        t4 = time.perf_counter()
        fused = fuse_features(self.filter.x, self.filter.p, obs, assoc.pairing, self.map.features.ids)
        times['fuse'] = 1e3 * (time.perf_counter() - t4)
        times['total'] = 1e3 * (time.perf_counter() - t0)
        self.last_update = stamp
        self.last_result = CycleResult(stamp, result, assoc.matched, len(obs), missing, fused, times)
        return self.last_result
