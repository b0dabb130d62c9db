"""The core of formation_localization imports without rclpy or formation_msgs."""
import importlib
import pkgutil
import sys


def test_core_modules_import_without_ros(monkeypatch):
    monkeypatch.setitem(sys.modules, 'rclpy', None)
    monkeypatch.setitem(sys.modules, 'formation_msgs', None)
    for name in [m for m in list(sys.modules) if m.startswith('formation_localization.core')]:
        monkeypatch.delitem(sys.modules, name)
    core = importlib.import_module('formation_localization.core')
    names = [info.name for info in pkgutil.iter_modules(core.__path__)]
    for expected in ('measurement', 'association', 'filters', 'fusion', 'validation', 'scenario', 'features'):
        assert expected in names
    for name in names:
        importlib.import_module(f'formation_localization.core.{name}')
