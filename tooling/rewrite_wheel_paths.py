"""Rewrite the wheel builder's Python paths in the venv's exported CMake files.

The ROS 2 message wheels were built under /opt/python/cp311-cp311 and their
exported CMake targets name that interpreter's include directory and numpy
include directory. Building our own rosidl package against them needs the
running interpreter's paths instead. Only files inside the venv are touched.
"""
import pathlib
import sys
import sysconfig


BUILDER_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILDER_SITE = '/opt/python/cp311-cp311/lib/python3.11/site-packages'


def rewrite(venv: pathlib.Path) -> int:
    """Replace builder paths under venv/share; return the number of files changed."""
    include = sysconfig.get_paths()['include']
    site = sysconfig.get_paths(vars={'base': str(venv), 'platbase': str(venv)})['purelib']
    changed = 0
    for path in (venv / 'share').rglob('*.cmake'):
        text = path.read_text()
        if BUILDER_INCLUDE not in text and BUILDER_SITE not in text:
            continue
        path.write_text(text.replace(BUILDER_INCLUDE, include).replace(BUILDER_SITE, site))
        changed += 1
    return changed


if __name__ == '__main__':
    count = rewrite(pathlib.Path(sys.argv[1]).resolve())
    print(f'[setup] rewrote wheel-builder paths in {count} CMake files')
