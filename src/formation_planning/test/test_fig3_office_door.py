"""Paper Fig. 3 (c, d, f) on formation_sim's office_door world and prior map."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from formation_localization.core.features import load_map_npz
from formation_planning.core.global_planner import merge_observed, plan_on_map
from formation_planning.core.grid import GridSpec
from formation_planning.core.risk_map import compute_risk_map

SIM = Path(__file__).resolve().parents[2] / 'formation_sim'
# Planner parameters of the reproduction (README "Fig. 3"): 0.17 m cells, 0.5 m footprint.
RESOLUTION, FOOTPRINT, SAMPLES = 0.17, 0.5, 1000
DOOR_NEAR = 1.0  # a path "goes through the door" if it passes within this of its centre [m]


@pytest.fixture(scope='module')
def office():
    world = yaml.safe_load((SIM / 'worlds' / 'office_door.yaml').read_text())
    stochastic_map, _, _ = load_map_npz(str(SIM / 'maps' / 'office_door.npz'))
    rm = compute_risk_map(stochastic_map, resolution=RESOLUTION, samples=SAMPLES, seed=0)
    start = (world['start']['x'], world['start']['y'])
    door = np.mean(np.array(world['doors'][0]['segment'], float), axis=0)
    return rm, start, tuple(world['goal']), door


def door_distance(path, door):
    return float(np.min(np.hypot(path[:, 0] - door[0], path[:, 1] - door[1])))


def test_threshold_0_1_goes_through_door_0_05_takes_corridor(office):
    rm, start, goal, door = office
    risky = plan_on_map(rm.risk, rm.grid, start, goal, FOOTPRINT, 'fixed', 0.1)
    safe = plan_on_map(rm.risk, rm.grid, start, goal, FOOTPRINT, 'fixed', 0.05)
    assert risky.ok and safe.ok
    assert door_distance(risky.xy, door) < DOOR_NEAR  # Fig. 3c
    assert door_distance(safe.xy, door) > 3.0  # Fig. 3d: the long curved corridor
    assert risky.cost < 0.75 * safe.cost  # shorter but riskier (~41 m vs ~61 m)
    exact = plan_on_map(rm.risk, rm.grid, start, goal, FOOTPRINT, 'exact', counts=rm.counts)
    assert exact.ok and exact.threshold < 0.05 and door_distance(exact.xy, door) > 3.0


def test_observed_closed_door_replans_through_corridor(office):
    # Fig. 3f: the door turns out closed; the observed local memory (5 cm, NaN = unseen) marks it.
    rm, start, goal, door = office
    obs_grid = GridSpec.around(door[0], door[1], 6.0, 6.0, 0.05)
    observed = np.full(obs_grid.shape, np.nan)
    xy = obs_grid.centres()
    seen = np.hypot(xy[..., 0] - door[0], xy[..., 1] - door[1]) < 2.5
    observed[seen] = 0.0
    observed[seen & (np.abs(xy[..., 1] - door[1]) < 0.05)] = 1.0  # closed door + jambs: one wall
    merged = merge_observed(rm.risk, rm.grid, observed, obs_grid)
    replanned = plan_on_map(merged, rm.grid, start, goal, FOOTPRINT, 'fixed', 0.1)
    assert replanned.ok and door_distance(replanned.xy, door) > 3.0
