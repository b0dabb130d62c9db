"""Every formation_sim.core module imports without rclpy or formation_msgs."""
import pkgutil
import subprocess
import sys

import formation_sim.core


def test_core_imports_without_ros():
    names = [m.name for m in pkgutil.iter_modules(formation_sim.core.__path__, 'formation_sim.core.')]
    assert {'formation_sim.core.world', 'formation_sim.core.raycast', 'formation_sim.core.robot',
            'formation_sim.core.prior_map', 'formation_sim.core.simulator'} <= set(names)
    code = ("import sys; sys.modules['rclpy'] = None; sys.modules['formation_msgs'] = None\n"
            "import importlib\n"
            f"for n in {names!r}: importlib.import_module(n)\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
