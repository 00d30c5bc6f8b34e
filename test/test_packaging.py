"""The package installs as ROS users expect: colcon build puts everything where ament/`ros2 run`/`ros2 launch` look.

Runs against `installed_prefix` (see conftest.py): the colcon package prefix <install-base>/catenary_ros.
"""
from __future__ import annotations

import ast
import configparser
import filecmp
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import EXECUTABLES, PACKAGE, REPO_ROOT

# package.xml must declare these: the nodes' ROS deps and the Python libraries' rosdep keys.
REQUIRED_EXEC_DEPENDS = {
    'rclpy', 'std_msgs', 'geometry_msgs', 'sensor_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'std_srvs',
    'visualization_msgs', 'python3-numpy', 'python3-scipy', 'python3-yaml',
}
# The console_scripts of common.md, exactly.
ENTRY_POINTS = {
    'catenary': 'catenary_ros.cli:main',
    'sim': 'catenary_ros.nodes.sim_node:main',
    'controller': 'catenary_ros.nodes.controller_node:main',
    'replay': 'catenary_ros.nodes.replay_node:main',
}
LAUNCH_ARGUMENTS = {'params_file', 'with_controller', 'controller_params_file'}


def share(prefix: Path) -> Path:
    return prefix / 'share' / PACKAGE


def test_ament_index_marker_installed(installed_prefix):
    marker = installed_prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'{marker} missing: ament_index (ros2 run/launch) would not find the package'


def test_package_xml_and_launch_installed(installed_prefix):
    for name in ('package.xml', 'launch/sim.launch.py'):
        installed = share(installed_prefix) / name
        assert installed.is_file(), f'{installed} not installed'
        assert filecmp.cmp(installed, REPO_ROOT / name, shallow=False), f'{installed} differs from the source'


def test_every_config_file_installed(installed_prefix):
    sources = sorted(p for p in (REPO_ROOT / 'config').glob('*') if p.suffix in ('.yaml', '.json'))
    names = {p.name for p in sources}
    # The launch file's and scripts/run.sh's default parameters file.
    assert 'sim.yaml' in names, 'config/sim.yaml (the sim node parameters file) is missing from the source tree'
    for src in sources:
        installed = share(installed_prefix) / 'config' / src.name
        assert installed.is_file(), f'{installed} not installed'
        assert filecmp.cmp(installed, src, shallow=False), f'{installed} differs from {src}'


@pytest.mark.parametrize('name', EXECUTABLES)
def test_executable_installed_where_ros2_run_looks(installed_prefix, name):
    exe = installed_prefix / 'lib' / PACKAGE / name
    assert exe.is_file(), f'{exe} missing (ros2 run looks in <prefix>/lib/<package>/)'
    assert os.access(exe, os.X_OK), f'{exe} is not executable'
    shebang = exe.read_text().splitlines()[0]
    assert shebang.startswith('#!'), f'{exe}: no shebang'
    interpreter = shebang[2:].strip().split()[0]
    assert os.access(interpreter, os.X_OK), f'{exe}: interpreter {interpreter} does not exist'


def test_entry_points_are_exactly_the_documented_ones(installed_prefix):
    py = f'python{sys.version_info.major}.{sys.version_info.minor}'
    egg_infos = list((installed_prefix / 'lib' / py / 'site-packages').glob(f'{PACKAGE}-*.egg-info'))
    assert len(egg_infos) == 1, f'expected one {PACKAGE} egg-info in the install, found {egg_infos}'
    parser = configparser.ConfigParser()
    parser.read(egg_infos[0] / 'entry_points.txt')
    scripts = {k: v.replace(' ', '') for k, v in parser['console_scripts'].items()}
    assert scripts == ENTRY_POINTS


def test_catenary_help_runs_from_install(installed_prefix, ros_env, tmp_path):
    exe = installed_prefix / 'lib' / PACKAGE / 'catenary'
    # cwd outside the repo so the installed copy of the package is the one imported.
    result = subprocess.run([str(exe), '--help'], env=ros_env, cwd=tmp_path, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, f'catenary --help exited {result.returncode}:\n{result.stderr[-3000:]}'
    assert 'usage' in result.stdout.lower()


def test_ament_index_resolves_the_installed_package(installed_prefix, monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join([str(installed_prefix), sys.prefix]))
    assert Path(get_package_share_directory(PACKAGE)).resolve() == share(installed_prefix).resolve()
    # ros2 run executes <package prefix>/lib/<package>/<executable>
    assert Path(get_package_prefix(PACKAGE)).resolve() == installed_prefix.resolve()
    # ROS itself (the venv's wheels) stays resolvable beside it
    assert Path(get_package_share_directory('std_msgs')).is_dir()


def _parse_package_xml(path: Path) -> dict:
    """name, format, build_type, license, version and dependency lists, via catkin_pkg when available."""
    try:
        from catkin_pkg.package import parse_package
    except ImportError:
        parse_package = None
    if parse_package is not None:
        pkg = parse_package(str(path))  # also validates against format 3 rules
        return {
            'name': pkg.name, 'format': pkg.package_format, 'version': pkg.version,
            'build_type': pkg.get_build_type(), 'licenses': [str(x) for x in pkg.licenses],
            'maintainers': [m.name for m in pkg.maintainers],
            'exec_depends': {d.name for d in pkg.exec_depends} | {d.name for d in pkg.run_depends},
            'test_depends': {d.name for d in pkg.test_depends},
        }
    root = ET.parse(path).getroot()
    texts = lambda tag: {e.text.strip() for e in root.iter(tag)}  # noqa: E731
    return {
        'name': root.findtext('name'), 'format': int(root.get('format', '1')), 'version': root.findtext('version'),
        'build_type': root.findtext('export/build_type'), 'licenses': sorted(texts('license')),
        'maintainers': sorted(texts('maintainer')),
        'exec_depends': texts('exec_depend') | texts('depend'),
        'test_depends': texts('test_depend') | texts('depend'),
    }


def test_package_xml_declares_what_the_nodes_need(installed_prefix):
    info = _parse_package_xml(share(installed_prefix) / 'package.xml')
    assert info['name'] == PACKAGE
    assert info['format'] == 3
    assert info['build_type'] == 'ament_python'
    assert info['licenses'] == ['Apache-2.0']
    assert 'catenary_ros developers' in info['maintainers']
    missing = REQUIRED_EXEC_DEPENDS - info['exec_depends']
    assert not missing, f'package.xml lacks exec_depend {sorted(missing)}'
    assert any('mcap' in d for d in info['exec_depends']), 'package.xml lacks an exec_depend for the mcap library'
    assert 'python3-pytest' in info['test_depends']


def test_package_xml_and_setup_py_agree_on_version(installed_prefix):
    info = _parse_package_xml(REPO_ROOT / 'package.xml')
    version = f'{sys.version_info.major}.{sys.version_info.minor}'
    site = installed_prefix / 'lib' / f'python{version}' / 'site-packages'
    egg_info = site / f'{PACKAGE}-{info["version"]}-py{version}.egg-info'
    assert egg_info.is_dir(), f'setup.py version differs from package.xml version {info["version"]}'


def test_setup_cfg_puts_scripts_in_lib_package():
    parser = configparser.ConfigParser()
    parser.read(REPO_ROOT / 'setup.cfg')
    assert parser['develop']['script_dir'] == f'$base/lib/{PACKAGE}'
    assert parser['install']['install_scripts'] == f'$base/lib/{PACKAGE}'


def test_launch_file_is_valid_and_starts_the_documented_nodes(installed_prefix):
    # `launch` is not installed here: check what can be checked without importing it.
    path = share(installed_prefix) / 'launch' / 'sim.launch.py'
    tree = ast.parse(path.read_text(), filename=str(path))
    compile(tree, str(path), 'exec')
    functions = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert {PACKAGE, 'sim', 'controller'} <= strings
    declared = set()
    for call in (n for n in ast.walk(tree) if isinstance(n, ast.Call)):
        func = call.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)
        if name == 'DeclareLaunchArgument' and call.args and isinstance(call.args[0], ast.Constant):
            declared.add(call.args[0].value)
    assert declared == LAUNCH_ARGUMENTS


# --- package.xml against the code's imports --------------------------------------------------------------------------
# Which rosdep key provides an imported top-level module. ROS packages are keys of their own name (the module is the
# package). Python libraries: the keys of ros/rosdistro's rosdep/base.yaml and rosdep/python.yaml that resolve on
# Ubuntu 24.04 (Jazzy).
ROS_PACKAGES = {
    'rclpy', 'rcl_interfaces', 'ament_index_python', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
    'sensor_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'std_srvs', 'visualization_msgs', 'launch', 'launch_ros',
}
PYTHON_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'mcap': 'mcap-ros2-support', 'mcap_ros2': 'mcap-ros2-support', 'zstandard': 'mcap-ros2-support',
    'rosbags': 'python3-rosbags-pip', 'pytest': 'python3-pytest', 'hypothesis': 'python3-hypothesis',
    'pandas': 'python3-pandas', 'psutil': 'python3-psutil', 'jinja2': 'python3-jinja2', 'tqdm': 'python3-tqdm',
    'rich': 'python3-rich', 'numba': 'python3-numba',
}
# Imported under `try: ... except ImportError` with a fallback, so not a dependency.
OPTIONAL = {'catkin_pkg'}
# Keys a package.xml may name: they exist in rosdistro. (python3-mcap-pip, python3-dask, python3-pyarrow,
# python3-zstandard, ruff do not: a package.xml naming them fails `rosdep install`.)
RESOLVING_KEYS = ROS_PACKAGES | set(PYTHON_KEYS.values()) | {'ament_copyright', 'ament_flake8', 'ament_pep257'}
# Libraries without a rosdep key: allowed only as optional extras, pinned in requirements.txt and documented as a pip
# install step. Module -> the requirements.txt name.
PIP_ONLY = {'dask': 'dask', 'distributed': 'dask', 'pyarrow': 'pyarrow'}


def _third_party_imports(directory: Path) -> dict:
    """Top-level module -> the first file importing it, for every import (also inside functions) under directory."""
    # the directory's own modules and the repository's own packages (catenary_ros, bench) are not dependencies
    local = {p.stem for p in directory.glob('*.py')} | {p.name for p in REPO_ROOT.iterdir()
                                                        if (p / '__init__.py').is_file()}
    found = {}
    for path in sorted(directory.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top not in local:
                    found.setdefault(top, path.relative_to(REPO_ROOT))
    return found


def _declared_keys():
    info = _parse_package_xml(REPO_ROOT / 'package.xml')
    return info['exec_depends'], info['test_depends']


def _undeclared(imports: dict, declared: set) -> list:
    requirements = (REPO_ROOT / 'requirements.txt').read_text()
    problems = []
    for module, where in sorted(imports.items()):
        if module in OPTIONAL:
            continue
        if module in PIP_ONLY:
            if f'{PIP_ONLY[module]}==' not in requirements and f'{PIP_ONLY[module]}[' not in requirements:
                problems.append(f'{module} ({where}): no rosdep key; pin {PIP_ONLY[module]} in requirements.txt')
            continue
        key = module if module in ROS_PACKAGES else PYTHON_KEYS.get(module)
        if key is None:
            problems.append(f'{module} ({where}): no known rosdep key; declare it in package.xml and in '
                            'test_packaging.py (or PIP_ONLY if rosdistro has none)')
        elif key not in declared:
            problems.append(f'{module} ({where}): package.xml lacks the key {key}')
    return problems


def test_package_xml_declares_every_import_of_the_package():
    exec_depends, _ = _declared_keys()
    imports = _third_party_imports(REPO_ROOT / PACKAGE)
    imports.update(_third_party_imports(REPO_ROOT / 'launch'))
    assert {'numpy', 'rclpy', 'rcl_interfaces', 'matplotlib', 'mcap'} <= imports.keys()  # the scan sees them
    problems = _undeclared(imports, exec_depends)
    assert not problems, 'undeclared dependencies:\n' + '\n'.join(problems)


def test_package_xml_declares_every_import_of_the_tests():
    exec_depends, test_depends = _declared_keys()
    problems = _undeclared(_third_party_imports(REPO_ROOT / 'test'), exec_depends | test_depends)
    assert not problems, 'undeclared test dependencies:\n' + '\n'.join(problems)


def test_every_package_xml_key_resolves_in_rosdistro():
    exec_depends, test_depends = _declared_keys()
    unknown = sorted((exec_depends | test_depends) - RESOLVING_KEYS)
    assert not unknown, f'package.xml names keys rosdep cannot resolve on Jazzy: {unknown}'


def test_the_import_scan_finds_an_undeclared_import(tmp_path, monkeypatch):
    """The check above can fail: a module importing a library package.xml does not name is reported."""
    (tmp_path / 'mod.py').write_text('def f():\n    import scipy.signal\n    import not_a_library_xyz\n')
    monkeypatch.setattr(sys.modules[__name__], 'REPO_ROOT', tmp_path)
    (tmp_path / 'requirements.txt').write_text('')
    problems = _undeclared(_third_party_imports(tmp_path), {'python3-numpy'})
    assert any('scipy' in p and 'python3-scipy' in p for p in problems)
    assert any('not_a_library_xyz' in p for p in problems)
