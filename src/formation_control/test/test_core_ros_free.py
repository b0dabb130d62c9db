"""The core imports without rclpy or formation_msgs."""
import importlib
import pkgutil
import sys


def test_core_modules_import_without_ros(monkeypatch):
    monkeypatch.setitem(sys.modules, 'rclpy', None)
    monkeypatch.setitem(sys.modules, 'formation_msgs', None)
    for name in [m for m in list(sys.modules) if m.startswith('formation_control')]:
        monkeypatch.delitem(sys.modules, name)
    core = importlib.import_module('formation_control.core')
    names = [m.name for m in pkgutil.iter_modules(core.__path__)]
    assert {'spring_damper', 'safety', 'leader_strategy', 'simulation', 'scenarios', 'se2'} <= set(names)
    for name in names:
        importlib.import_module(f'formation_control.core.{name}')
