"""formation_msgs <-> numpy conversions shared by every node that handles features.

One implementation, used by the observers, the leader's filter, the map server
and the planners. Arrays are assigned through array.array (FACTS: element
checks on numpy assignment cost ~60 ms per million elements).
"""
from __future__ import annotations

import array
from typing import Iterable

import numpy as np
from formation_msgs.msg import Feature, FeatureObservations, Pose2DWithCovariance, StochasticMap as StochasticMapMsg

from formation_localization.core.features import (FeatureSet, StochasticMap, validate_feature_set,
                                                  validate_stochastic_map)


def feature_set_from_msgs(features: Iterable[Feature], validate: bool = True) -> FeatureSet:
    """Return a FeatureSet from Feature messages; ValueError on invalid content."""
    features = list(features)
    n = len(features)
    types = np.array([f.type for f in features], dtype=np.int64)
    if np.any((types < 0) | (types > 127)):  # uint8 on the wire; int8 here (an OverflowError otherwise)
        raise ValueError('feature type must be POINT (0) or LINE (1)')
    result = FeatureSet(
        types=types.astype(np.int8),
        params=np.array([f.params for f in features], dtype=float).reshape(n, 2),
        covariances=np.array([f.covariance for f in features], dtype=float).reshape(n, 2, 2),
        endpoints=np.array([f.endpoints for f in features], dtype=float).reshape(n, 4),
        ids=np.array([f.id for f in features], dtype=np.int32),
    )
    if validate:
        validate_feature_set(result)
    return result


def feature_msgs_from_set(features: FeatureSet) -> list[Feature]:
    """Return Feature messages for a FeatureSet."""
    out = []
    for i in range(len(features)):
        msg = Feature()
        msg.type = int(features.types[i])
        msg.id = int(features.ids[i])
        msg.params = features.params[i].astype(float).tolist()
        msg.covariance = features.covariances[i].reshape(4).astype(float).tolist()
        msg.endpoints = features.endpoints[i].astype(float).tolist()
        out.append(msg)
    return out


def observations_from_msg(msg: FeatureObservations) -> FeatureSet:
    """Return the (validated) feature set of an observation message."""
    return feature_set_from_msgs(msg.features)


def stochastic_map_from_msg(msg: StochasticMapMsg) -> StochasticMap:
    """Return a validated StochasticMap; ValueError naming the problem otherwise."""
    features = feature_set_from_msgs(msg.features)
    dim = 2 * len(features)
    cov = np.asarray(msg.joint_covariance, dtype=float)
    if cov.size != dim * dim:
        raise ValueError(f'joint_covariance has {cov.size} entries, expected {dim * dim} for {len(features)} features')
    result = StochasticMap(features, cov.reshape(dim, dim))
    validate_stochastic_map(result)
    return result


def stochastic_map_to_msg(stochastic_map: StochasticMap, msg: StochasticMapMsg | None = None) -> StochasticMapMsg:
    """Fill (or create) a StochasticMap message from a StochasticMap."""
    msg = msg or StochasticMapMsg()
    msg.features = feature_msgs_from_set(stochastic_map.features)
    msg.joint_covariance = array.array('d', np.ascontiguousarray(stochastic_map.joint_covariance, dtype=float).tobytes())
    return msg


def pose2d_msg(pose: np.ndarray, covariance: np.ndarray) -> Pose2DWithCovariance:
    """Return a Pose2DWithCovariance for pose [x, y, theta] and its 3x3 covariance."""
    msg = Pose2DWithCovariance()
    msg.x, msg.y, msg.theta = (float(v) for v in pose)
    msg.covariance = np.asarray(covariance, dtype=float).reshape(9).tolist()
    return msg
