"""The Schmidt (consider) filter's covariance is the exact error covariance in the linear limit.

With every random input (map draw, initial error, odometry and observation noise) scaled by a tiny
eps, the filter is a linear system and its error is e_k = eps A_k z, z the stacked standard-normal
inputs. A_k is built column by column (one replay per input) and A_k A_kᵀ must equal P_k: the
consider bookkeeping (P_RM propagated and updated, the map never updated) is exact; so is the joint
filter's (the map's mean and covariance updated too). The ekf, which treats the map noise as white,
must fail the same check (the test can fail).
"""
import numpy as np
import pytest

from formation_control.core import formation_model as fm
from formation_control.core.se2 import wrap_angle
from formation_localization.core import scenario as sc
from formation_localization.core.association import stack_observations
from formation_localization.core.features import LINE, POINT, FeatureSet, normalize_line
from formation_localization.core.filters import FormationFilter, Pairings
from formation_localization.core.measurement import features_in_robot_frame

ROBOTS, STEPS, EPS = 2, 5, 1e-6


class _Fixed:
    """Stand-in generator returning a given array (sample_true_map / observe draw from it)."""

    def __init__(self, x):
        self.x = x

    def standard_normal(self, *args, **kwargs):
        return self.x if self.x is not None else np.zeros(*args)


def _setup():
    stochastic_map = sc.synthetic_corridor_map(length=10.0)
    traj = sc.formation_trajectory(ROBOTS, STEPS)
    est = stochastic_map.features
    visible = [[o.ids.copy() for o in sc.observe(traj.states[k + 1], est, _Fixed(None))] for k in range(STEPS)]
    sizes = [2 * len(est), 3 * ROBOTS, 3 * ROBOTS * STEPS, sum(2 * ids.size for v in visible for ids in v)]
    return stochastic_map, traj, visible, np.cumsum([0] + sizes)


def _errors(name, z, stochastic_map, traj, visible, offs):
    """Return the filter's errors / EPS (T, 3m) and covariances (T, 3m, 3m) for inputs EPS z."""
    q_u = sc.odometry_covariances(ROBOTS)
    chol_q = np.linalg.cholesky(q_u)
    p0 = np.diag(np.tile(np.square([0.05, 0.05, 0.02]), ROBOTS))
    truth = sc.sample_true_map(stochastic_map, _Fixed(EPS * z[offs[0]:offs[1]]))
    x0 = traj.states[0] + np.linalg.cholesky(p0) @ (EPS * z[offs[1]:offs[2]])
    filt = FormationFilter(name, x0, p0, stochastic_map)
    z_odo = z[offs[2]:offs[3]].reshape(STEPS, ROBOTS, 3)
    z_obs = z[offs[3]:offs[4]]
    pos, errs, covs = 0, [], []
    for k in range(STEPS):
        filt.predict(traj.increments[k] + np.einsum('kij,kj->ki', chol_q, EPS * z_odo[k]), q_u)
        poses, _ = fm.absolute_poses(traj.states[k + 1])
        per = []
        for i, pose in enumerate(poses):
            ids = visible[k][i]
            h, _, _ = features_in_robot_frame(np.broadcast_to(pose, (len(truth), 3)), truth.types, truth.params)
            types = truth.types[ids]
            cov = np.zeros((ids.size, 2, 2))
            cov[types == POINT] = np.eye(2) * sc.POINT_SIGMA ** 2
            cov[types == LINE] = np.diag(np.square(sc.LINE_SIGMA))
            noise = z_obs[pos:pos + 2 * ids.size].reshape(-1, 2)
            pos += 2 * ids.size
            params = h[ids] + EPS * np.einsum('kij,kj->ki', np.linalg.cholesky(cov), noise)
            params[types == LINE, 0], params[types == LINE, 1] = normalize_line(params[types == LINE, 0],
                                                                                params[types == LINE, 1])
            per.append(FeatureSet(types, params, cov, np.zeros((ids.size, 4)), truth.ids[ids]))
        obs = stack_observations(per)
        assert filt.update(Pairings.from_association(obs, obs.features.ids.astype(int))).ok
        e = traj.states[k + 1] - filt.x
        e[2::3] = wrap_angle(e[2::3])
        errs.append(e / EPS)
        covs.append(filt.p.copy())
    return np.array(errs), np.array(covs)


def _normalised_covariance_eigenvalues(name):
    """Return the eigenvalues of P_k^-1/2 Cov(e_k) P_k^-T/2 for every step (T, 3m)."""
    setup = _setup()
    dim = setup[-1][-1]
    _, p = _errors(name, np.zeros(dim), *setup)
    a = np.zeros((STEPS, 3 * ROBOTS, dim))
    for j in range(dim):
        z = np.zeros(dim)
        z[j] = 1.0
        a[:, :, j] = _errors(name, z, *setup)[0]
    true_cov = np.einsum('tid,tjd->tij', a, a)
    chol = np.linalg.cholesky(p)
    whitened = np.linalg.solve(chol, np.swapaxes(np.linalg.solve(chol, true_cov), 1, 2))
    return np.linalg.eigvalsh(0.5 * (whitened + np.swapaxes(whitened, 1, 2)))


@pytest.mark.parametrize('name', ['schmidt', 'joint'])
def test_schmidt_covariance_is_the_exact_error_covariance_in_the_linear_limit(name):
    """schmidt (map considered) and joint (map estimated too): both keep the exact bookkeeping."""
    eig = _normalised_covariance_eigenvalues(name)
    assert np.max(np.abs(eig - 1.0)) < 1e-3, eig


def test_joint_estimate_is_more_accurate_than_the_consider_one_in_the_linear_limit():
    """The joint filter also updates the map, so its exact error covariance is below schmidt's (trace)."""
    setup = _setup()
    dim = setup[-1][-1]
    traces = {}
    for name in ('schmidt', 'joint'):
        _, p = _errors(name, np.zeros(dim), *setup)
        traces[name] = np.trace(p[-1])
    assert traces['joint'] < traces['schmidt'], traces


@pytest.mark.parametrize('name', ['ekf'])
def test_the_check_fails_for_a_filter_that_ignores_the_map_correlation(name):
    eig = _normalised_covariance_eigenvalues(name)
    assert np.max(eig) > 1.5  # over-confident: the true error covariance exceeds P
