"""Locate the package's data (worlds/, maps/, config/): installed share first, then the source tree."""
from __future__ import annotations

from pathlib import Path

PACKAGE = 'formation_sim'
_SOURCE_ROOT = Path(__file__).resolve().parents[1]  # src/formation_sim (symlink/egg-link installs)


def data_dirs(kind: str) -> list[Path]:
    """Return existing directories that hold ``kind`` ('worlds', 'maps', 'config'), best first."""
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE)) / kind)
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    dirs.append(_SOURCE_ROOT / kind)
    return [d for d in dirs if d.is_dir()]


def resolve_world_path(name_or_path: str) -> Path:
    """Return the YAML file of a world name (searched in data_dirs('worlds')) or path; WorldError."""
    from formation_sim.core.world import resolve_world_path as _resolve
    return _resolve(name_or_path, data_dirs('worlds'))


def resolve_map_path(world_name: str) -> Path:
    """Return maps/<world_name>.npz from data_dirs('maps'); FileNotFoundError with one line otherwise."""
    for d in data_dirs('maps'):
        p = d / f'{world_name}.npz'
        if p.is_file():
            return p
    raise FileNotFoundError(f'map file {world_name}.npz: not found in {", ".join(map(str, data_dirs("maps")))}')
