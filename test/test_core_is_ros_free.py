"""catenary_ros.core must not depend on ROS: it is the physics, usable (and tested) without rclpy.

Two checks: a static one (no import of a ROS module anywhere in the core's source, and no import of the package's
ROS-side subpackages), and a dynamic one (importing every core module in a fresh interpreter where importing any
ROS module raises). Runs in the compat job too (no rclpy installed there).
"""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
CORE_DIR = REPO_ROOT / 'catenary_ros' / 'core'

# Top-level modules that are ROS: client library, middleware, generated interfaces, ament, launch.
ROS_MODULES = {
    'rclpy', 'rcl', 'rmw', 'rpyutils', 'ament_index_python', 'launch', 'launch_ros', 'ros2cli', 'rosbag2_py',
    'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs', 'std_msgs', 'std_srvs', 'geometry_msgs', 'sensor_msgs',
    'diagnostic_msgs', 'visualization_msgs', 'unique_identifier_msgs', 'service_msgs', 'type_description_interfaces',
}
ROS_PREFIXES = ('rcl', 'rmw', 'rosidl', 'ament_', 'ros2')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')


def is_ros_module(name: str) -> bool:
    top = name.split('.')[0]
    return top in ROS_MODULES or top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


def core_sources() -> list[Path]:
    return sorted(CORE_DIR.rglob('*.py'))


def package_of(path: Path) -> str:
    """The package that relative imports in `path` are relative to."""
    parts = path.relative_to(REPO_ROOT).with_suffix('').parts
    return '.'.join(parts[:-1])  # for pkg/__init__.py too: its package is pkg


def imported_modules(source: str, package: str, filename: str = '<source>') -> list[tuple[int, str]]:
    """(line, absolute module name) of every import statement in `source`, relative imports resolved."""
    found = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ''
            if node.level:
                parts = package.split('.')
                base = '.'.join(parts[:len(parts) - (node.level - 1)])
                module = f'{base}.{module}' if module else base
            found.append((node.lineno, module))
    return found


def is_outside_core(module: str) -> bool:
    """Other parts of this package (nodes, recording, cli) may use ROS: the core must not import them."""
    top = module.split('.')[0]
    return top == 'catenary_ros' and not (module == 'catenary_ros.core' or module.startswith('catenary_ros.core.'))


def test_core_exists():
    assert (CORE_DIR / '__init__.py').is_file(), f'{CORE_DIR} is not a package'
    assert any(p.name == 'simulation.py' for p in core_sources()), 'catenary_ros/core/simulation.py missing'


def test_core_sources_import_no_ros():
    offending = []
    for path in core_sources():
        rel = path.relative_to(REPO_ROOT)
        for line, module in imported_modules(path.read_text(), package_of(path), str(rel)):
            if is_ros_module(module) or is_outside_core(module):
                offending.append(f'{rel}:{line}: import {module}')
    assert not offending, 'catenary_ros/core must stay ROS-free:\n' + '\n'.join(offending)


def test_static_check_sees_ros_and_escaping_imports():
    # The static check is only as good as its import resolution: exercise it on a known file.
    source = (
        'import numpy as np\n'
        'from . import fem\n'
        'from .fem.beam import Beam\n'
        'from ..nodes import sim_node\n'
        'import rclpy.node\n'
        'def f():\n'
        '    from geometry_msgs.msg import WrenchStamped\n'
    )
    modules = [m for _, m in imported_modules(source, 'catenary_ros.core')]
    assert modules == ['numpy', 'catenary_ros.core', 'catenary_ros.core.fem.beam', 'catenary_ros.nodes',
                       'rclpy.node', 'geometry_msgs.msg']
    flagged = [m for m in modules if is_ros_module(m) or is_outside_core(m)]
    assert flagged == ['catenary_ros.nodes', 'rclpy.node', 'geometry_msgs.msg']
    assert package_of(CORE_DIR / 'sub' / 'x.py') == 'catenary_ros.core.sub'
    assert package_of(CORE_DIR / '__init__.py') == 'catenary_ros.core'


def test_ros_module_classifier():
    assert is_ros_module('rclpy.node') and is_ros_module('geometry_msgs.msg') and is_ros_module('std_srvs.srv')
    assert not is_ros_module('numpy') and not is_ros_module('scipy.sparse') and not is_ros_module('yaml')


_BLOCKED_IMPORT_PROBE = r'''
import importlib, json, pkgutil, sys

ROS_MODULES = set(json.loads(sys.argv[1]))
PREFIXES, SUFFIXES = tuple(json.loads(sys.argv[2])), tuple(json.loads(sys.argv[3]))

class BlockRos:
    """Meta path finder that makes every ROS import fail loudly, wherever it comes from."""
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if top in ROS_MODULES or top.startswith(PREFIXES) or top.endswith(SUFFIXES):
            raise ImportError(f'ROS module {name!r} imported while importing the core')
        return None

sys.meta_path.insert(0, BlockRos())
import catenary_ros.core.simulation  # noqa: F401  the entry point of the core
import catenary_ros.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, 'catenary_ros.core.')]
for name in names:
    importlib.import_module(name)
print(json.dumps(sorted(names)))
'''


def test_core_imports_with_ros_blocked(tmp_path):
    argv = [sys.executable, '-c', _BLOCKED_IMPORT_PROBE,
            json.dumps(sorted(ROS_MODULES)), json.dumps(ROS_PREFIXES), json.dumps(ROS_SUFFIXES)]
    env = {'PATH': '/usr/bin:/bin', 'PYTHONPATH': str(REPO_ROOT), 'PYTHONDONTWRITEBYTECODE': '1'}
    # Keep the re-exec guard of the ROS wheels' bootstrap (if any), so the probe does not restart itself.
    env.update({k: v for k, v in os.environ.items()
                if k in ('_ROS_WHEELS_BOOTSTRAP_COMPLETE', 'LD_LIBRARY_PATH', 'HOME')})
    result = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f'importing catenary_ros.core with ROS blocked failed:\n{result.stderr[-4000:]}'
    imported = json.loads(result.stdout.strip().splitlines()[-1])
    assert 'catenary_ros.core.simulation' in imported
