"""Ament resource index look-ups (packages, prefixes, executables, interfaces)."""
from __future__ import annotations

import os

from ros2cli_lite.errors import CliError

_INDEX = os.path.join('share', 'ament_index', 'resource_index')


def prefixes() -> list[str]:
    """Return the AMENT_PREFIX_PATH entries, first wins."""
    return [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def resources(resource_type: str) -> dict[str, str]:
    """Return {name: prefix} of every resource of a type (first prefix wins)."""
    found: dict[str, str] = {}
    for prefix in prefixes():
        folder = os.path.join(prefix, _INDEX, resource_type)
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            if name.startswith('.') or not os.path.isfile(os.path.join(folder, name)):
                continue
            found.setdefault(name, prefix)
    return found


def resource_content(resource_type: str, name: str) -> str:
    """Return the content of a resource file, '' when absent."""
    prefix = resources(resource_type).get(name)
    if prefix is None:
        return ''
    with open(os.path.join(prefix, _INDEX, resource_type, name), encoding='utf-8') as handle:
        return handle.read()


def package_names() -> list[str]:
    """Return all package names, sorted."""
    return sorted(resources('packages'))


def package_prefix(package: str) -> str:
    """Return the install prefix of a package or raise CliError."""
    prefix = resources('packages').get(package)
    if prefix is None:
        raise CliError(f"Package '{package}' not found")
    return prefix


def package_share(package: str) -> str:
    """Return share/<package> of a package or raise CliError."""
    return os.path.join(package_prefix(package), 'share', package)


def executables(package: str) -> list[str]:
    """Return the paths of the executables in lib/<package> (recursive), sorted."""
    lib = os.path.join(package_prefix(package), 'lib', package)
    paths = []
    for dirpath, dirnames, filenames in os.walk(lib):
        dirnames[:] = [d for d in dirnames if not d.startswith('.') and d != '__pycache__']
        for name in filenames:
            path = os.path.join(dirpath, name)
            if os.access(path, os.X_OK) and os.path.isfile(path):
                paths.append(path)
    return sorted(paths)


def find_executable(package: str, name: str) -> str:
    """Return the one path lib/<package>/<name> or raise CliError."""
    matches = [p for p in executables(package) if os.path.basename(p) == name]
    if not matches:
        raise CliError(f"No executable found: '{name}' in package '{package}'")
    if len(matches) > 1:
        raise CliError(f"Multiple executables found for '{name}': " + ', '.join(matches))
    return matches[0]


def interfaces(package: str) -> list[str]:
    """Return the interface entries 'msg/Name', 'srv/Name', 'action/Name' of a package."""
    names = set()
    for line in resource_content('rosidl_interfaces', package).splitlines():
        line = line.strip()
        base, ext = os.path.splitext(line)
        if ext in ('.msg', '.srv', '.action') or (ext == '.idl' and '/' in base):
            names.add(base)
    return sorted(names)


def interface_packages() -> list[str]:
    """Return the packages that register interfaces, sorted."""
    return sorted(resources('rosidl_interfaces'))


def interface_path(type_name: str) -> str:
    """Return the path of the .msg/.srv/.action file of 'pkg/msg/Name' or raise CliError."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] not in ('msg', 'srv', 'action'):
        raise CliError(f"Invalid interface type '{type_name}': expected 'pkg/msg/Name'")
    package, kind, name = parts
    try:
        share = package_share(package)
    except CliError:
        raise CliError(f"Unknown package '{package}'") from None
    path = os.path.join(share, kind, name + '.' + kind)
    if not os.path.isfile(path):
        raise CliError(f"Unknown interface '{type_name}'")
    return path
