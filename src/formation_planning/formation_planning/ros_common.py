"""ROS-side helpers shared by the planning nodes: QoS, message <-> array conversion, diagnostics, main()."""
from __future__ import annotations

import array
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from formation_msgs.msg import RiskMap as RiskMapMsg
from nav_msgs.msg import MapMetaData, OccupancyGrid
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from formation_control.node_runtime import ConfigError, run_node as run  # noqa: F401 - re-exported
from formation_control.ros_common import path_msg, path_xy, yaw_quaternion  # noqa: F401 - re-exported (one Path builder, one parser)
from formation_localization.core.validation import MAX_ABS
from formation_planning.core.grid import GridSpec
from formation_planning.core.risk_map import occupancy_values

# Maps and latched plans: a late joiner gets the last one.
MAP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1)
# The mission status (/mission/status): latched, so a late joiner still learns the plan's threshold and
# replan count. Volatile, a mission monitor whose subscription matched after the one EXECUTING status
# of a run without replans never got it (session 12, door_opens with 2 robots: threshold NaN).
STATUS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST, depth=10)
# State, local paths, local status, requests.
STATE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
# Fused features: best effort accepts both reliable and best-effort publishers; only the newest matters.
FUSED_QOS = qos_profile_sensor_data
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
DIAGNOSTICS_PERIOD = 1.0  # [s]
WARN_THROTTLE = 5.0  # [s]


def declare(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare a parameter with a description and return its value."""
    return node.declare_parameter(name, default, ParameterDescriptor(description=description)).value


# A risk map's grid: cells of 1 mm to 100 m, origin within MAX_ABS (1000 km, the localization's bound).
MIN_RESOLUTION, MAX_RESOLUTION = 1e-3, 1e2  # [m]


def grid_from_info(info: MapMetaData) -> GridSpec:
    """Return the GridSpec of a MapMetaData (origin orientation assumed identity)."""
    return GridSpec(float(info.origin.position.x), float(info.origin.position.y), float(info.resolution),
                    int(info.width), int(info.height))


def info_from_grid(grid: GridSpec) -> MapMetaData:
    """Return MapMetaData for a grid."""
    info = MapMetaData()
    info.resolution = float(grid.resolution)
    info.width, info.height = int(grid.width), int(grid.height)
    info.origin.position.x, info.origin.position.y = float(grid.origin_x), float(grid.origin_y)
    info.origin.orientation.w = 1.0
    return info


def risk_map_msg(risk: np.ndarray, se: np.ndarray, grid: GridSpec, samples: int, header: Any) -> RiskMapMsg:
    """Return a RiskMap message (risk/standard error as float32, row-major)."""
    msg = RiskMapMsg()
    msg.header = header
    msg.info = info_from_grid(grid)
    msg.risk = array.array('f', np.ascontiguousarray(risk, dtype=np.float32).tobytes())
    msg.standard_error = array.array('f', np.ascontiguousarray(se, dtype=np.float32).tobytes())
    msg.samples = int(samples)
    return msg


def occupancy_msg(risk: np.ndarray, grid: GridSpec, header: Any) -> OccupancyGrid:
    """Return an OccupancyGrid (0..100, -1 unknown) of a risk grid."""
    msg = OccupancyGrid()
    msg.header = header
    msg.info = info_from_grid(grid)
    msg.data = array.array('b', occupancy_values(risk).tobytes())
    return msg


def risk_from_msg(msg: RiskMapMsg, allow_nan: bool = False) -> tuple[np.ndarray, GridSpec]:
    """Return (risk (H, W), grid) of a RiskMap message; ValueError naming the problem."""
    grid = grid_from_info(msg.info)
    if grid.width <= 0 or grid.height <= 0:
        raise ValueError(f'risk map grid is empty ({grid.width} x {grid.height})')
    # The observed map is pooled by prior / observed resolution: 1e-300 m asked for 1e299-cell blocks.
    if not MIN_RESOLUTION <= grid.resolution <= MAX_RESOLUTION:
        raise ValueError(f'risk map resolution {grid.resolution:g} m outside [{MIN_RESOLUTION:g}, {MAX_RESOLUTION:g}]')
    if not max(abs(grid.origin_x), abs(grid.origin_y)) <= MAX_ABS:  # NaN fails too
        raise ValueError(f'risk map origin ({grid.origin_x:g}, {grid.origin_y:g}) beyond {MAX_ABS:g} m')
    risk = np.asarray(msg.risk, dtype=float)
    if risk.size != grid.cells:
        raise ValueError(f'risk map has {risk.size} cells, info says {grid.cells}')
    finite = np.isfinite(risk)
    if not allow_nan and not finite.all():
        raise ValueError('risk map contains NaN or inf')
    if np.any((risk[finite] < 0) | (risk[finite] > 1)):
        raise ValueError('risk outside [0, 1]')
    return risk.reshape(grid.shape), grid


def diagnostics_msg(node: Node, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticArray:
    """Return a one-status DiagnosticArray for this node."""
    st = DiagnosticStatus()
    st.level = level  # DiagnosticStatus.OK / WARN / ERROR (bytes)
    st.name = f'formation_planning/{node.get_name()}'
    st.hardware_id = 'formation_planning'
    st.message = message
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    out = DiagnosticArray()
    out.header.stamp = node.get_clock().now().to_msg()
    out.status = [st]
    return out


def percentile_ms(samples: list[float], q: float) -> float:
    """Return the q-th percentile of recent timings [ms] (nan if none)."""
    return float(np.percentile(samples, q)) if samples else float('nan')
