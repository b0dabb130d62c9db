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

import bisect
import math
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from formation_control.core import formation_model as fm
from formation_control.core.se2 import wrap_angle
from formation_localization.core.checkpoint import Checkpoint
from formation_localization.core.association import Observations, associate, stack_observations
from formation_localization.core.features import POINT, FeatureSet, StochasticMap
from formation_localization.core.filters import DEFAULT_MD_VARIANT, FormationFilter, Pairings, UpdateResult
from formation_localization.core.fusion import FusedView, fuse_features
from formation_localization.core.range_offset import fit_to_covariances, offset_gains
from formation_localization.core.validation import InputError, check_robot, check_stamp, checked_map

BATCH_KINDS = ('complete', 'incomplete', 'odometry_behind')  # LeaderPipeline.batch_counts' keys
ODOM_STAMP_SLACK = 1e-6  # [s] an odometry stamp this close to a batch's counts as the batch's
ODOM_HISTORY = 200  # odometry poses kept per robot [1]


def newest_index_at(history, stamp: float) -> int:
    """Return the index of the newest (stamp, pose) of ``history`` (increasing stamps) stamped at or before
    ``stamp``, -1 if none is."""
    return bisect.bisect_right(history, stamp + 1e-9, key=lambda entry: entry[0]) - 1


def odometry_path(history, since: float | None, until: float) -> tuple[float, float]:
    """Return (distance [m], rotation [rad]) driven from the odometry pose stamped ``since`` to the
    newest stamped at or before ``until``: the sums of the absolute increments between consecutive
    poses of ``history`` ((stamp, pose (3,)) in increasing stamps). (0, 0) if ``since`` is None.

    A turn back and forth within one cycle nets to zero but wears the wheels twice: the noise
    grows with this path, not with the net increment (README "Odometry noise").
    """
    if since is None or not history:
        return 0.0, 0.0
    k0, k1 = max(newest_index_at(history, since), 0), newest_index_at(history, until)
    if k1 <= k0:
        return 0.0, 0.0
    poses = np.array([history[k][1] for k in range(k0, k1 + 1)])
    steps = np.diff(poses, axis=0)
    return float(np.hypot(steps[:, 0], steps[:, 1]).sum()), float(np.abs(wrap_angle(steps[:, 2])).sum())


def odometry_increment_covariance(sigma_fixed, variance_per_metre, variance_per_radian,
                                  distance: float, rotation: float) -> np.ndarray:
    """Return the (3, 3) covariance Q_u of one cycle's odometry increment [x, y, yaw] (robot frame)
    that drives the prediction (paper eq. 2, whose Q the paper leaves to the platform):
    var_j = sigma_fixed_j² + variance_per_metre_j · distance + variance_per_radian_j · rotation.

    Variance linear in the distance driven and the angle turned (independent errors per wheel
    revolution, a random walk), as the simulated platform draws it (formation_sim core/robot.py);
    the floor covers the odometry stamp against the scan's and a base at rest.
    """
    var = (np.square(np.asarray(sigma_fixed, dtype=float)) + np.asarray(variance_per_metre, dtype=float) * distance
           + np.asarray(variance_per_radian, dtype=float) * rotation)
    return np.diag(var)


def concatenate_feature_sets(sets: list[FeatureSet]) -> FeatureSet:
    """Return one FeatureSet with the features of ``sets`` in order."""
    if len(sets) == 1:
        return sets[0]
    return FeatureSet(np.concatenate([s.types for s in sets]), np.concatenate([s.params for s in sets]),
                      np.concatenate([s.covariances for s in sets]), np.concatenate([s.endpoints for s in sets]),
                      np.concatenate([s.ids for s in sets]))


@dataclass
class PipelineConfig:
    """Parameters of the leader's cycle."""

    robot_ids: list[str]
    filter_name: str = 'md_ekf'
    md_variant: str = DEFAULT_MD_VARIANT
    initial_state: np.ndarray | None = None  # x_R (3m,)
    initial_sigma: tuple[float, float, float] = (0.1, 0.1, 0.05)  # [m, m, rad]
    # Odometry increment noise (odometry_increment_covariance): a floor per cycle [m, m, rad] plus
    # variances per metre driven [m²/m, m²/m, rad²/m] and per radian turned [m²/rad, m²/rad, rad²/rad].
    # The defaults are the simulated Pioneer's (formation_sim config/sim.yaml: k_dd, k_thd, k_thth).
    odom_sigma_fixed: tuple[float, float, float] = (0.005, 0.005, 0.003)
    odom_variance_per_metre: tuple[float, float, float] = (0.0004, 0.0001, 0.000076)
    odom_variance_per_radian: tuple[float, float, float] = (0.0, 0.0, 0.0012)
    ic_probability: float = 0.99
    jc_probability: float = 0.99
    gather_window: float = 0.15  # observations within this of the batch stamp belong to it [s]
    gather_deadline: float = 0.3  # process a batch this long after its first arrival [s]
    max_future: float = 0.5  # [s]
    # 1 sigma of the range offset common to one scan, per sensor (observation message ``sensor``) [m];
    # must equal the observers' range_bias_sigma. Sensors not listed: no common offset.
    range_bias_sigma: dict = field(default_factory=dict)
    # A map feature pairs at most once per 'robot' or per 'scan' (one laser of one robot): with
    # 'robot' the second laser's view of a wall stays unpaired and JCBB branches over which one.
    pair_once_per: str = 'robot'
    # Corners are intersections of two lines of the same message: paired and fused, but only
    # used in the filter update when this is true (they would count their lines' noise twice).
    update_with_corners: bool = False
    stale_after: float = 1.0  # a robot whose newest observation is older than this is reported stale [s]
    # Map lines parallel within this many sigma share the direction of their position Jacobian
    # (core.parallel_lines; 0 = each line's own map angle, paper eq. 5).
    parallel_line_sigma: float = 3.0
    # ... and at least the family-wise threshold that splits truly parallel lines of the map with at most
    # this probability (Bonferroni over its line pairs; 0 = parallel_line_sigma alone).
    parallel_line_false_split: float = 0.001
    # md_ekf differences a feature only against the same robot's previous sighting (core.filters.md_update's
    # within_robot; README "Differencing within a robot"); False: the paper's Λ over all robots.
    difference_within_robot: bool = True
    # md_ekf: pairings whose differenced innovation fails this chi-square gate are left out of the update
    # (core.filters.differenced_outliers, counted as 'differenced_outlier'); 0 = every pairing is used.
    differenced_gate: float = 0.999
    # md_ekf: keep the state's cross-covariance with the map (core.filters.md_update's map_cross).
    track_map_cross: bool = True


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
    missing_sensors: list[str] = field(default_factory=list)  # '<robot>/<sensor>' seen before, absent now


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
        self.batch_counts: Counter = Counter()  # cycles per BATCH_KINDS (process)
        self.last_update: float | None = None
        self._odom: list[deque] = [deque(maxlen=ODOM_HISTORY) for _ in range(m)]
        # REP 105: each robot's odom frame starts at its initial pose, so the first prediction
        # integrates the odometry from the origin (a restart replaces this with its checkpoint's).
        self._odom_at_cycle: list[np.ndarray | None] = [np.zeros(3) for _ in range(m)]
        self._odom_stamp_at_cycle: list[float | None] = [None] * m  # its stamp (odometry_path); None: unknown
        self._batches: dict[float, dict] = {}
        self._sensors: list[set] = [set() for _ in range(m)]  # sensors each robot has reported
        self._heard: list[dict[str, float]] = [{} for _ in range(m)]  # newest plausible stamp per sensor
        self.last_observation: list[float | None] = [None] * m  # newest accepted observation stamp per robot
        self.last_result: CycleResult | None = None
        self._restored_p_rm: np.ndarray | None = None  # a checkpoint's map cross-covariance, until the map is set
        self.restored_stamp: float | None = None  # stamp of the checkpoint this pipeline resumed from
        self.discarded_checkpoint = False
        self._fresh_start = (self.x0.copy(), self.p0.copy())

    # ---------------------------------------------------------------- restart

    def checkpoint(self) -> Checkpoint | None:
        """Snapshot for a restart (core/checkpoint.py); None before the first cycle."""
        if self.filter is None or self.last_update is None or any(o is None for o in self._odom_at_cycle):
            return None
        return Checkpoint(list(self.config.robot_ids), self.last_update, self.filter.x.copy(), self.filter.p.copy(),
                          self.filter.p_rm.copy(), np.array(self._odom_at_cycle, dtype=float))

    def restore(self, ck: Checkpoint) -> str:
        """Resume from a checkpoint of the same formation; return '' or why it cannot be used."""
        if ck.robot_ids != list(self.config.robot_ids):
            return f'robots {ck.robot_ids} differ from {self.config.robot_ids}'
        self._fresh_start = (self.x0.copy(), self.p0.copy())
        self.restored_stamp = ck.stamp
        self.x0, self.p0 = ck.x.copy(), ck.p.copy()
        self._odom_at_cycle = [row.copy() for row in ck.odom]
        self._odom_stamp_at_cycle = [None] * len(self.config.robot_ids)
        self.last_update = ck.stamp
        self._restored_p_rm = ck.p_rm
        if self.filter is not None:
            self.filter.x, self.filter.p = ck.x.copy(), ck.p.copy()
            self.set_map(self.map)
        return ''

    def discard_restore(self) -> None:
        """Odometry older than the checkpoint: a new run (time started again), not a restart."""
        x0, p0 = self._fresh_start
        self.x0, self.p0 = x0, p0
        self._odom_at_cycle = [np.zeros(3) for _ in self.config.robot_ids]
        self._odom_stamp_at_cycle = [None] * len(self.config.robot_ids)
        self.last_update = None
        self.restored_stamp = None
        self.discarded_checkpoint = True
        self._restored_p_rm = None
        if self.filter is not None:
            self.filter.x, self.filter.p = x0.copy(), p0.copy()
            self.filter.set_map(self.map)

    # ---------------------------------------------------------------- inputs

    def reject(self, reason: str, count: int = 1) -> str:
        """Count ``count`` rejections of one reason and return the reason."""
        self.rejected[reason] += count
        return reason

    def set_map(self, stochastic_map: StochasticMap) -> str:
        """Install the a-priori map; return '' or the rejection reason."""
        try:
            checked_map(stochastic_map)
        except InputError as exc:
            return self.reject(exc.reason)
        self.map = stochastic_map
        if self.filter is None:
            self.filter = FormationFilter(self.config.filter_name, self.x0, self.p0, stochastic_map,
                                          self.config.md_variant, self.config.parallel_line_sigma,
                                          self.config.track_map_cross, self.config.parallel_line_false_split,
                                          self.config.difference_within_robot, self.config.differenced_gate)
        else:
            self.filter.set_map(stochastic_map)
        restored = self._restored_p_rm
        # The same map again after a restart: keep the cross-covariance (schmidt). Not for joint: the
        # checkpoint has no refined map, and its cross-covariance with the a-priori map need not be PSD.
        if restored is not None and restored.shape == self.filter.p_rm.shape and self.filter.name != 'joint':
            self.filter.p_rm = restored.copy()
        self._restored_p_rm = None
        return ''

    def add_odometry(self, robot_id: str, stamp: float, pose: np.ndarray, now: float | None = None) -> str:
        """Store an odometry pose [x, y, yaw] in the robot's odom frame; return '' or the reason."""
        if self.restored_stamp is not None and self.last_result is None and np.isfinite(stamp) \
                and stamp < self.restored_stamp - 1e-6:
            self.discard_restore()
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

    def add_observations(self, robot_id: str, stamp: float, features: FeatureSet, now: float | None = None,
                         sensor: str = '') -> str:
        """Queue one robot's (validated) features of one scan of ``sensor``; return '' or the reason.

        A robot with several lasers sends one message per laser and scan; a batch waits for
        every sensor of every robot heard within ``stale_after`` of the batch stamp (or for its
        deadline). A message rejected as too old still tells that its sensor is alive again, so a
        restarted robot is waited for from its next scan on.
        """
        try:
            i = check_robot(robot_id, self.config.robot_ids)
            check_stamp(stamp, None, now, self.config.max_future)
            heard = self._heard[i]
            heard[sensor] = max(stamp, heard.get(sensor, stamp))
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
        self._batches[key]['obs'].setdefault(i, {})[sensor] = features
        self._sensors[i].add(sensor)
        self.last_observation[i] = stamp if self.last_observation[i] is None else max(self.last_observation[i], stamp)
        return ''

    def robot_status(self, now: float | None) -> dict[str, str]:
        """Return, per configured robot, 'ok', 'never' (no observation accepted yet) or 'stale <age> s'.

        Ages are in the stamps' clock (sim time under use_sim_time); without ``now`` only 'never' is told.
        """
        out = {}
        for rid, last in zip(self.config.robot_ids, self.last_observation):
            if last is None:
                out[rid] = 'never'
            elif now is not None and now - last > self.config.stale_after:
                out[rid] = f'stale {now - last:.1f} s'
            else:
                out[rid] = 'ok'
        return out

    # ---------------------------------------------------------------- cycle

    def expected_sensors(self, i: int, stamp: float) -> set[str]:
        """Sensors of robot i a batch at ``stamp`` waits for: those heard within stale_after of it.

        A dead robot (or laser) is not waited for once it has been silent for stale_after, so the
        others' batches go on at their own pace instead of at the deadline; its diagnostics say
        'stale'. A robot never heard from is not waited for either (the first batch goes without it).
        """
        return {sn for sn, last in self._heard[i].items() if stamp - last <= self.config.stale_after}

    def ready_batches(self, now: float | None = None) -> list[float]:
        """Return batch stamps that are complete or past their deadline, oldest first, and every
        older batch with them.

        An older batch still waiting (a follower's message lost and being resent) could no longer
        be used once a newer one is processed, so it goes first, incomplete: its scan cycle gets a
        state from the observations that did arrive instead of none (the two-host link: ~20 % of
        the cycles had no state while the older batch waited out its deadline).
        """
        t = time.monotonic() if now is None else now
        m = len(self.config.robot_ids)
        ready = [k for k, b in self._batches.items()
                 if all(self.expected_sensors(i, k) <= set(b['obs'].get(i, {})) for i in range(m))
                 or t - b['first'] >= self.config.gather_deadline]
        newest = max(ready, default=-math.inf)
        return sorted(k for k in self._batches if k <= newest)

    def _odom_entry_at(self, i: int, stamp: float) -> tuple[float, np.ndarray] | None:
        """Return robot i's newest odometry (stamp, pose) stamped at or before ``stamp`` (the oldest if none is;
        None if there is none). The history's stamps increase strictly (add_odometry), so a bisection finds it."""
        hist = self._odom[i]
        if not hist:
            return None
        return hist[max(newest_index_at(hist, stamp), 0)]

    def _odom_at(self, i: int, stamp: float) -> np.ndarray | None:
        """Return robot i's newest odometry pose stamped at or before ``stamp`` (see _odom_entry_at)."""
        entry = self._odom_entry_at(i, stamp)
        return None if entry is None else entry[1]

    def _increments(self, stamp: float) -> tuple[np.ndarray, np.ndarray]:
        m = len(self.config.robot_ids)
        u = np.zeros((m, 3))
        cov = np.zeros((m, 3, 3))
        for i in range(m):
            entry = self._odom_entry_at(i, stamp)
            prev = self._odom_at_cycle[i]
            distance = rotation = 0.0
            if entry is not None and prev is not None:
                u[i] = fm.odometry_increment(prev, entry[1])
                distance, rotation = odometry_path(self._odom[i], self._odom_stamp_at_cycle[i], entry[0])
                # never less than the net increment (the first cycle, after a restart or a gap in the history)
                distance, rotation = max(distance, float(np.hypot(u[i, 0], u[i, 1]))), max(rotation, abs(u[i, 2]))
            if entry is not None:
                self._odom_at_cycle[i] = entry[1]
                self._odom_stamp_at_cycle[i] = entry[0]
            cov[i] = odometry_increment_covariance(self.config.odom_sigma_fixed, self.config.odom_variance_per_metre,
                                                   self.config.odom_variance_per_radian, distance, rotation)
        return u, cov

    def process(self, stamp: float) -> CycleResult | None:
        """Run one cycle on the batch keyed ``stamp``; None if no map yet."""
        batch = self._batches.pop(stamp)
        for k in [k for k in self._batches if k < stamp]:  # older batches can no longer be used
            self._batches.pop(k)
            self.reject('stamp_old')
        if self.filter is None or self.map is None:
            return None
        if any(len(h) == 0 for h in self._odom):
            # No odometry of some robot yet (its subscription matched later than the observations', as
            # after a restart): predicting with u = 0 would leave the outage's motion out of this cycle.
            self.reject('no_odometry')
            return None
        times = {}
        t0 = time.perf_counter()
        m = len(self.config.robot_ids)
        missing = [self.config.robot_ids[i] for i in range(m) if i not in batch['obs']]
        # Processed at its deadline with a sensor it waited for absent (late or lost): counted, as the
        # consistency of the update depends on it (a diagnostic value and a summary field).
        late = any(self.expected_sensors(i, stamp) - set(batch['obs'].get(i, {})) for i in range(m))
        self.batch_counts['incomplete' if late else 'complete'] += 1
        if any(not h or h[-1][0] < stamp - ODOM_STAMP_SLACK for h in self._odom):
            self.batch_counts['odometry_behind'] += 1  # predicted to an older odometry than the scan's
        missing_sensors = [f'{self.config.robot_ids[i]}/{sn}' for i in range(m) if i in batch['obs']
                           for sn in sorted(self._sensors[i] - set(batch['obs'][i]))]
        per_robot, offset, group = self._gather(batch['obs'])
        obs: Observations = stack_observations(per_robot)
        times['gather'] = 1e3 * (time.perf_counter() - t0)
        t1 = time.perf_counter()
        u, cov = self._increments(stamp)
        pred = self.filter.predict(u, cov)
        times['predict'] = 1e3 * (time.perf_counter() - t1)
        t2 = time.perf_counter()
        assoc = associate(self.filter.x, self.filter.p, self.map, obs,
                          self.config.ic_probability, self.config.jc_probability,
                          scan=group if self.config.pair_once_per == 'scan' else None)
        times['associate'] = 1e3 * (time.perf_counter() - t2)
        t3 = time.perf_counter()
        used = assoc.pairing
        if not self.config.update_with_corners:
            used = np.where(obs.features.types == POINT, -1, assoc.pairing)
        result = self.filter.update(Pairings.from_association(obs, used, offset, group)) if pred.ok else pred
        times['update'] = 1e3 * (time.perf_counter() - t3)
        if not result.ok:
            self.reject('filter_failure')
        if result.dropped:
            self.reject('differenced_outlier', result.dropped)
        t4 = time.perf_counter()
        fused = fuse_features(self.filter.x, self.filter.p, obs, assoc.pairing, self.map.features.ids)
        times['fuse'] = 1e3 * (time.perf_counter() - t4)
        times['total'] = 1e3 * (time.perf_counter() - t0)
        self.last_update = stamp
        self.last_result = CycleResult(stamp, result, assoc.matched, len(obs), missing, fused, times, missing_sensors)
        return self.last_result

    def _gather(self, by_robot: dict) -> tuple[list[FeatureSet | None], np.ndarray, np.ndarray]:
        """Return per-robot feature sets (sensors concatenated, sorted by name) and, per observation in
        stacking order, the common range-offset column σ_b g (K, 2) and its scan group (K,)."""
        per_robot: list[FeatureSet | None] = []
        offsets, groups = [], []
        gid = 0
        for i in range(len(self.config.robot_ids)):
            sets = by_robot.get(i)
            if not sets:
                per_robot.append(None)
                continue
            parts = []
            for sensor in sorted(sets):
                fs = sets[sensor]
                if not len(fs):
                    continue
                sigma = float(self.config.range_bias_sigma.get(sensor, 0.0))
                col = (fit_to_covariances(sigma * offset_gains(fs), fs.covariances) if sigma > 0
                       else np.zeros((len(fs), 2)))
                parts.append(fs)
                offsets.append(col)
                groups.append(np.full(len(fs), gid))
                gid += 1
            per_robot.append(concatenate_feature_sets(parts) if parts else None)
        if not offsets:
            return per_robot, np.zeros((0, 2)), np.zeros(0, dtype=int)
        return per_robot, np.concatenate(offsets), np.concatenate(groups)
