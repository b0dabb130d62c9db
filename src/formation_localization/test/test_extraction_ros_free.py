"""The extraction core (and every core module) imports without rclpy or formation_msgs."""
from __future__ import annotations

import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[1] / 'formation_localization' / 'core'

SCRIPT = """
import importlib, sys
sys.modules['rclpy'] = None
sys.modules['formation_msgs'] = None
for name in sys.argv[1:]:
    importlib.import_module(name)
assert 'formation_localization.core.extraction' in sys.modules
print('ok', len(sys.argv) - 1)
"""


def test_core_modules_import_without_ros():
    modules = sorted('formation_localization.core.' + p.stem for p in CORE.glob('*.py') if p.stem != '__init__')
    assert 'formation_localization.core.extraction' in modules
    # A fresh interpreter, so nothing imported by other tests hides a ROS dependency.
    result = subprocess.run([sys.executable, '-c', SCRIPT, *modules], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f'ok {len(modules)}'
