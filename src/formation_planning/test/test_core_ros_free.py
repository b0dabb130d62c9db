"""The planning core imports without rclpy or formation_msgs."""
import importlib
import pkgutil
import sys


def test_core_imports_without_ros(monkeypatch):
    monkeypatch.setitem(sys.modules, 'rclpy', None)
    monkeypatch.setitem(sys.modules, 'formation_msgs', None)
    import formation_planning.core as core
    names = [m.name for m in pkgutil.iter_modules(core.__path__)]
    assert {'grid', 'rasterise', 'risk_map', 'global_planner', 'local_planner'} <= set(names)
    for name in names:
        full = f'formation_planning.core.{name}'
        sys.modules.pop(full, None)
        importlib.import_module(full)
