"""Entry point: ``python -m ros2cli_lite`` or ``python path/to/ros2cli_lite/__main__.py``."""
import os
import sys

if __package__ in (None, ''):
    # Run as a script: import the package from its parent dir, and drop this
    # dir from sys.path so our module names cannot shadow real packages.
    _here = os.path.dirname(os.path.abspath(__file__))
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or '.') != _here]
    sys.path.insert(0, os.path.dirname(_here))

from ros2cli_lite.cli import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
