"""risk_map node: a-priori stochastic map (/map/features) -> sampled risk grid (paper section 3.1)."""
from __future__ import annotations

from typing import Any

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from formation_msgs.msg import RiskMap as RiskMapMsg, StochasticMap as StochasticMapMsg
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from formation_localization.conversions import stochastic_map_from_msg
from formation_planning.core.risk_map import DEFAULT_MARGIN, compute_risk_map, feature_extent
from formation_planning.ros_common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, MAP_QOS, WARN_THROTTLE, ConfigError,
                                           declare, diagnostics_msg, occupancy_msg, risk_map_msg, run)

DEFAULT_RESOLUTION = 0.17  # [m/cell] the Fig. 3 reproduction's cell size (README)
DEFAULT_SAMPLES = 1000  # [1] standard error <= 0.016 per cell
MAX_MAP_CELLS = 4_000_000  # risk grid cells; the 250 m loop at 0.17 m needs < 0.5 M; beyond: garbage [1]


class RiskMapNode(Node):
    """Publish the sampled risk map of each received stochastic map."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('risk_map', **kwargs)
        self.resolution = float(declare(self, 'resolution', DEFAULT_RESOLUTION, 'risk grid cell size [m]'))
        self.samples = int(declare(self, 'samples', DEFAULT_SAMPLES, 'joint-Gaussian samples of the map [1]'))
        self.seed = int(declare(self, 'seed', 0, 'sampling seed (fixed for reproducible maps)'))
        self.margin = float(declare(self, 'margin', DEFAULT_MARGIN, 'grid margin around the features [m]'))
        if not (0.0 < self.resolution <= 5.0):
            raise ConfigError(f'parameter resolution must be in (0, 5] m, got {self.resolution}')
        if not (1 <= self.samples <= 1_000_000):
            raise ConfigError(f'parameter samples must be in [1, 1e6], got {self.samples}')
        if self.margin < 0.0:
            raise ConfigError(f'parameter margin must be >= 0, got {self.margin}')
        self.risk_pub = self.create_publisher(RiskMapMsg, '/planning/risk_map', MAP_QOS)
        self.grid_pub = self.create_publisher(OccupancyGrid, '/planning/risk_map_grid', MAP_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(StochasticMapMsg, '/map/features', self.on_map, MAP_QOS)
        self.create_timer(DIAGNOSTICS_PERIOD, self.on_diagnostics_timer)
        self.stats = {'maps_received': 0, 'maps_rejected': 0, 'last_rejection': '', 'compute_ms': float('nan'),
                      'cells': 0, 'features': 0, 'samples': self.samples}

    def on_map(self, msg: StochasticMapMsg) -> None:
        """Validate the map, sample its risk grid and publish it (float and OccupancyGrid)."""
        self.stats['maps_received'] += 1
        try:
            if msg.header.frame_id not in ('', 'map'):
                raise ValueError(f'map frame {msg.header.frame_id[:40]!r} is not map')
            stochastic_map = stochastic_map_from_msg(msg)
            x0, y0, x1, y1 = feature_extent(stochastic_map.features)
            cells = ((x1 - x0 + 2 * self.margin) / self.resolution) * ((y1 - y0 + 2 * self.margin) / self.resolution)
            if not cells <= MAX_MAP_CELLS:  # memory and minutes of sampling: garbage, not a map
                raise ValueError(f'map needs {cells:.3g} grid cells (> {MAX_MAP_CELLS})')
            t0 = time.perf_counter()
            rm = compute_risk_map(stochastic_map, self.resolution, self.samples, self.seed, self.margin)
            self.stats['compute_ms'] = round(1e3 * (time.perf_counter() - t0), 1)
        except ValueError as exc:
            self.stats['maps_rejected'] += 1
            self.stats['last_rejection'] = str(exc)
            self.get_logger().warn(f'rejected stochastic map: {exc}', throttle_duration_sec=WARN_THROTTLE)
            return
        header = msg.header
        header.frame_id = header.frame_id or 'map'
        self.risk_pub.publish(risk_map_msg(rm.risk, rm.standard_error, rm.grid, rm.samples, header))
        self.grid_pub.publish(occupancy_msg(rm.risk, rm.grid, header))
        self.stats['cells'] = rm.grid.cells
        self.stats['features'] = len(stochastic_map.features)
        self.get_logger().info(f'risk map {rm.grid.width}x{rm.grid.height} from {len(stochastic_map.features)} '
                               f'features in {self.stats["compute_ms"]} ms')

    def on_diagnostics_timer(self) -> None:
        """Publish counters and the last computation time."""
        level = DiagnosticStatus.WARN if self.stats['maps_rejected'] else DiagnosticStatus.OK
        message = 'waiting for /map/features' if not self.stats['cells'] else 'risk map published'
        self.diag_pub.publish(diagnostics_msg(self, level, message, self.stats))


def main(args: list[str] | None = None) -> None:
    """Run the risk_map node."""
    run('risk_map', RiskMapNode, args)


if __name__ == '__main__':
    main()
