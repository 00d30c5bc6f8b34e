"""Shared fixtures: local-only DDS, the colcon-installed package, and running its executables.

No ROS import at module level: the ROS-free core tests (test/test_core_*.py) also run in a venv without rclpy.

Fixtures
- ``ros_domain_id``    (session) the ROS_DOMAIN_ID of this test run: 10 + pid % 90, or $CATENARY_TEST_DOMAIN_ID.
- (autouse, session)   os.environ gets that ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so rclpy used
                       in-process by tests stays on this machine and off other runs' domains.
- ``installed_prefix`` (session) Path of the colcon *package* prefix, i.e. ``<install-base>/catenary_ros`` (isolated
                       layout, colcon's default), holding lib/catenary_ros/<executables>, share/catenary_ros/...,
                       lib/pythonX.Y/site-packages. It is $CATENARY_INSTALL_PREFIX when set (scripts/test.sh sets it
                       to the repo's freshly built install/catenary_ros), under `colcon test` the package's prefix on
                       AMENT_PREFIX_PATH, else a `colcon build` into a pytest tmp dir.
- ``ros_env``          (function) dict env for subprocesses: AMENT_PREFIX_PATH = installed prefix + venv (sys.prefix),
                       PYTHONPATH with the installed site-packages, local DDS, unbuffered output.
- ``start_installed``  (function) factory: start_installed('sim', '--ros-args', '-p', 'x:=1') -> InstalledProcess;
                       proc.stop() sends SIGINT and returns (exit code, stdout, stderr). Processes still running at the
                       end of the test are stopped (SIGINT, then SIGKILL) so none outlive it.
- ``wait_until``       (function) wait_until(predicate, timeout_s, what) polls instead of sleeping a fixed time.

Tiers (markers registered in pytest.ini, given here at collection): ``ros`` for a test whose module imports ROS or
that uses the installed package (DDS, rclpy); ``slow`` for one that starts the installed executables, is listed in
_SLOW_TESTS (several seconds each) or is marked slow itself (the benchmark harness, test_bench_results.py);
``unit`` for the rest (in-process, no ROS).
``python -m pytest -m "not slow"`` is the quick round; scripts/test.sh runs everything.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import pytest

from test_core_is_ros_free import imported_modules, is_ros_module

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'catenary_ros'
EXECUTABLES = ('catenary', 'sim', 'controller', 'replay')
# Domain of this run, fixed for the whole session. A ROS_DOMAIN_ID inherited from the shell is deliberately ignored:
# it may be the user's robot network. 10..99 keeps clear of 0 (the default everyone uses).
_DOMAIN_ID = int(os.environ.get('CATENARY_TEST_DOMAIN_ID', 10 + os.getpid() % 90))


def local_dds_env(env: dict[str, str], domain_id: int = _DOMAIN_ID) -> dict[str, str]:
    """Make `env` (modified in place and returned) keep DDS discovery on localhost, on this run's domain."""
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # Deprecated in Jazzy; if both are set rcl warns and the old one may win.
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


def pytest_configure(config):
    # As early as possible: before any test module imports rclpy (rcl reads these at rclpy.init()).
    local_dds_env(os.environ)


#: fixtures that run the installed package in other processes, over DDS
_INSTALLED_FIXTURES = {'start_installed', 'ros_env', 'installed_prefix'}
#: tests of several seconds each (long passes of the model, CLI runs in subprocesses, kill and split recordings);
#: by module, then function name (all its parametrizations). A renamed test drops back into the quick round.
_SLOW_TESTS = {
    'test_cli': {
        'test_a_modal_basis_being_computed_is_announced_once_also_by_the_workers',
        'test_a_pass_that_fails_in_a_worker_is_the_same_one_line_error', 'test_bad_arguments_exit_2_in_one_line',
        'test_ctrl_c_ends_a_parallel_sweep_and_its_workers', 'test_jobs_give_the_same_rows_in_the_order_of_the_speeds',
        'test_run_json_one_object_per_pantograph_and_speed', 'test_run_table_and_plots',
        'test_set_plots_go_to_a_directory_per_variant', 'test_set_refuses_bad_keys_and_values_in_one_line',
        'test_set_runs_every_combination_as_if_the_file_were_edited', 'test_set_table_marks_each_variant',
        'test_speed_above_70_percent_of_wave_speed_warns', 'test_stiffness_command',
        'test_validate_refuses_a_speed_outside_the_table', 'test_wave_speed_command',
        'test_validate_exit_status_follows_the_rows', 'test_validate_with_jobs_gives_the_same_rows',
        'test_run_prints_and_plots_the_line_features',
        'test_a_plain_run_shows_its_progress_on_stderr_but_not_with_json'},
    'test_core_analyses': {
        'test_a_pass_after_a_failed_one_is_that_of_a_new_simulation',
        'test_a_pass_runner_builds_a_new_simulation_for_another_model_mesh_or_step',
        'test_moving_load_at_low_speed_approaches_static_deflection',
        'test_passes_of_one_model_reuse_the_simulation_and_give_the_same_rows',
        'test_passes_of_two_pantographs_reuse_the_simulation_and_give_the_same_rows',
        'test_run_speeds_gives_one_row_per_pantograph_and_speed', 'test_stiffness_is_periodic_across_middle_spans',
        'test_two_pantographs_200m_apart_on_the_seed_line',
        'test_two_pantographs_farther_apart_than_the_line_run_like_one'},
    'test_core_fastpath': {
        'test_fast_path_equals_plain_path_across_span_recycling',
        'test_fast_path_equals_plain_path_as_the_command_and_the_speed_change',
        'test_fast_path_equals_plain_path_under_a_prescribed_force',
        'test_fast_path_equals_plain_path_with_slack_droppers_and_contact_loss',
        'test_fast_path_equals_plain_path_with_two_pantographs'},
    'test_core_is_ros_free': {'test_core_imports_with_ros_blocked'},
    'test_core_modal': {
        'test_computing_a_basis_is_logged_and_reading_it_back_is_not',
        'test_modal_passes_reuse_the_simulation_and_give_the_same_rows',
        'test_modal_simulation_interface_reset_and_cache',
        'test_modal_static_deflection_with_residual_equals_the_direct_static_solve',
        'test_modal_with_every_mode_is_the_direct_method',
        'test_modes_of_a_tensioned_pinned_beam_match_the_closed_form',
        'test_truncated_modal_statistics_agree_with_the_direct_method'},
    'test_core_physics': {
        'test_contact_is_unilateral_and_consistent', 'test_fast_three_level_path_equals_one_step_newmark',
        'test_free_vibration_keeps_energy_over_10000_steps', 'test_rayleigh_damping_removes_energy',
        'test_tension_only_droppers_carry_no_compression'},
    'test_core_simulation': {'test_continuous_mode_matches_a_long_single_pass',
                             'test_single_pass_finishes_at_end_of_line_or_window'},
    'test_node_heap': {'test_peak_rss_is_the_processs_own_not_its_parents'},
    'test_plots': {'test_the_plots_are_written'},
    'test_recording_loader': {'test_catenary_cli_reports_a_foreign_file_in_one_line',
                              'test_config_parameters_and_attachment_come_back',
                              'test_split_by_size_and_by_duration_gives_complete_files'},
    'test_recording_recover': {'test_sigkill_loses_at_most_the_flush_interval',
                               'test_truncated_files_recover_every_complete_chunk'},
    'test_html_report': {'test_a_study_page_shows_the_line_features_of_its_passes',
                         'test_a_recording_page_shows_the_recorded_line_features',
        'test_a_study_page_has_the_table_and_every_figure',
        'test_a_batch_run_output_page_shows_what_the_rows_have',
        'test_an_unreadable_input_is_one_line',
        'test_a_recording_page',
        'test_a_batch_run_output_page_shows_its_dropper_lines'},
    'test_recording_report': {'test_single_pantograph_report_equals_batch_statistics',
                              'test_two_pantographs_side_by_side_and_cli_json',
                              'test_recorded_dropper_forces_are_summarised_per_dropper_in_the_window',
                              'test_every_dropper_recorded_every_step_gives_the_batch_pass_rows',
                              'test_irregularities_are_described_and_drawn_from_the_recorded_model',
                              'test_roof_motion_recorded_and_prescribed_over_the_window',
        'test_plot_scaled_to_the_window_titled_with_line_and_speed_and_linked',
        'test_a_recorded_roof_motion_belongs_to_its_pantograph'},
    'test_recording_roundtrip': {'test_memory_kept_per_closed_chunk_is_small'},
    'test_tables': {   # (they share the computed document: ~40 s)
        'test_the_committed_document_and_readme_summary_are_what_the_code_computes',
        'test_a_doctored_cell_fails_the_check_naming_it',
        'test_a_readme_without_the_markers_or_with_another_summary_fails_the_check',
        'test_out_writes_the_document_and_only_the_readme_block'},
    'test_studies': {
        'test_a_study_shows_its_progress_on_stderr_but_not_with_json',
        'test_a_study_resumes_running_only_the_missing_passes',
        'test_a_store_refuses_another_model_or_axis_in_one_line',
        'test_bad_scheduler_addresses_are_refused',
        'test_failing_passes_are_rows_with_their_error_and_the_study_goes_on',
        'test_load_study_gives_the_rows_in_the_study_order',
        'test_scheduler_without_dask_is_a_one_line_error'},
    'test_core_irregularities': {
        'test_a_sinusoidal_profile_shows_in_the_contact_force_at_v_over_lambda'},
    'test_core_base_motion': {
        'test_roof_motion_at_the_chain_mode_excites_it_as_the_closed_form_says',
        'test_time_and_position_tables_drive_the_roof_as_the_sines_do'},
    'test_core_static_force': {
        'test_long_run_mean_contact_force_is_static_plus_aero_less_chain_stiffness_times_mean_head_height'},
    'test_core_guard': {
        'test_the_batch_cli_ends_a_breaching_pass_with_an_error_row_and_exit_1'},
    'test_core_dropper_forces': {
        'test_batch_dropper_statistics_are_the_per_step_extremes_and_change_nothing_else'},
}
_module_uses_ros: dict[str, bool] = {}


def _uses_ros(path: Path) -> bool:
    """The test module imports a ROS module somewhere (at the top, in a test, or via importorskip)."""
    key = str(path)
    if key not in _module_uses_ros:
        source = path.read_text()
        modules = [name for _, name in imported_modules(source, '', key)]
        _module_uses_ros[key] = (any(is_ros_module(name) for name in modules)
                                 or "importorskip('rclpy')" in source or 'importorskip("rclpy")' in source)
    return _module_uses_ros[key]


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = Path(str(item.fspath)).stem
        installed = bool(_INSTALLED_FIXTURES & set(getattr(item, 'fixturenames', ())))
        function = getattr(item, 'originalname', None) or item.name
        if installed or function in _SLOW_TESTS.get(module, ()):
            item.add_marker(pytest.mark.slow)
        if installed or _uses_ros(Path(str(item.fspath))):
            item.add_marker(pytest.mark.ros)
        if not any(next(item.iter_markers(name), None) for name in ('slow', 'ros')):
            item.add_marker(pytest.mark.unit)


@pytest.fixture(scope='session', autouse=True)
def _local_dds_session():
    """Keep in-process rclpy local for the whole session (again here, in case a plugin changed os.environ)."""
    local_dds_env(os.environ)
    yield


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    return _DOMAIN_ID


def _site_packages(prefix: Path) -> Path:
    """Where colcon's ament_python build puts the package's modules inside an install prefix."""
    return prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages'


def _colcon_executable() -> list[str]:
    # The colcon of this interpreter's environment (the venv), so the build uses this Python too.
    candidate = Path(sysconfig.get_path('scripts')) / 'colcon'
    return [str(candidate) if candidate.exists() else (shutil.which('colcon') or 'colcon')]


def _check_prefix(prefix: Path) -> Path:
    missing = [p for p in (prefix / 'lib' / PACKAGE, prefix / 'share' / PACKAGE) if not p.is_dir()]
    if missing:
        pytest.fail(f'{prefix} is not an install prefix of {PACKAGE}: missing {", ".join(map(str, missing))}',
                    pytrace=False)
    return prefix


def _colcon_test_prefix() -> str:
    """Under `colcon test` (COLCON=1): the prefix colcon built, first on AMENT_PREFIX_PATH (as on a ROS machine)."""
    if os.environ.get('COLCON') != '1':
        return ''
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'lib' / PACKAGE / 'sim').is_file():
            return prefix
    return ''


@pytest.fixture(scope='session')
def installed_prefix(tmp_path_factory) -> Path:
    """Path of the colcon package prefix <install-base>/catenary_ros (see module docstring)."""
    preset = os.environ.get('CATENARY_INSTALL_PREFIX') or _colcon_test_prefix()
    if preset:
        return _check_prefix(Path(preset).resolve())
    base = tmp_path_factory.mktemp('colcon')
    cmd = _colcon_executable() + [
        '--log-base', str(base / 'log'), 'build',
        '--paths', str(REPO_ROOT),
        '--build-base', str(base / 'build'),
        '--install-base', str(base / 'install'),
    ]
    env = dict(os.environ)
    # Building needs no ament prefix; an unrelated one only makes colcon-ros warn.
    env.pop('AMENT_PREFIX_PATH', None)
    try:
        result = subprocess.run(cmd, cwd=base, env=env, capture_output=True, text=True, timeout=600)
    except FileNotFoundError as exc:
        pytest.fail(f'colcon not found ({exc}); install requirements.txt (scripts/setup_env.sh)', pytrace=False)
    if result.returncode != 0:
        pytest.fail(f'colcon build failed (exit {result.returncode}):\n'
                    f'{result.stdout[-4000:]}\n{result.stderr[-4000:]}', pytrace=False)
    return _check_prefix(base / 'install' / PACKAGE)


@pytest.fixture
def ros_env(installed_prefix: Path) -> dict[str, str]:
    """Environment for subprocesses running the installed package (what `source install/setup.bash` would give)."""
    env = dict(os.environ)
    ament = [str(installed_prefix), sys.prefix]
    ament += [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p and p not in ament]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(ament)
    python_path = [str(_site_packages(installed_prefix))]
    python_path += [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p and p not in python_path]
    env['PYTHONPATH'] = os.pathsep.join(python_path)
    env['PATH'] = os.pathsep.join([str(Path(sysconfig.get_path('scripts'))), env.get('PATH', '')])
    env['PYTHONUNBUFFERED'] = '1'            # logs reach the files while the process runs
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'    # plain text to match on
    return local_dds_env(env)


class InstalledProcess:
    """One running installed executable; output goes to files (a full pipe would block the process)."""

    def __init__(self, argv: list[str], env: dict[str, str], cwd: Path, log_dir: Path):
        self.argv = argv
        self.name = Path(argv[0]).name
        log_dir.mkdir(parents=True, exist_ok=True)
        self._out_path = Path(tempfile.mkstemp(prefix=f'{self.name}-', suffix='.stdout', dir=log_dir)[1])
        self._err_path = self._out_path.with_suffix('.stderr')
        self._out = self._out_path.open('w')
        self._err = self._err_path.open('w')
        # Own session: a Ctrl-C on pytest is not delivered twice; stop() below is what ends it.
        self.popen = subprocess.Popen(argv, env=env, cwd=cwd, stdout=self._out, stderr=self._err,
                                      stdin=subprocess.DEVNULL, start_new_session=True)
        self.result: tuple[int, str, str] | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def stdout(self) -> str:
        """Output so far (also while running)."""
        return self._out_path.read_text(errors='replace')

    def stderr(self) -> str:
        return self._err_path.read_text(errors='replace')

    def _finish(self) -> tuple[int, str, str]:
        if self.result is None:
            self._out.close()
            self._err.close()
            self.result = (self.popen.returncode, self.stdout(), self.stderr())
        return self.result

    def wait(self, timeout_s: float) -> tuple[int, str, str]:
        """Wait for the process to exit by itself; raises subprocess.TimeoutExpired (process left running)."""
        self.popen.wait(timeout=timeout_s)
        return self._finish()

    def stop(self, timeout_s: float = 15.0) -> tuple[int, str, str]:
        """SIGINT (as Ctrl-C in `ros2 run`), wait; SIGKILL if it does not exit in time (exit code then -9)."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=10)
        return self._finish()


@pytest.fixture
def start_installed(installed_prefix: Path, ros_env: dict[str, str], tmp_path: Path):
    """Factory: start_installed(executable, *args, env=None, cwd=None) -> InstalledProcess."""
    started: list[InstalledProcess] = []

    def start(executable: str, *args: str, env: dict[str, str] | None = None,
              cwd: Path | None = None) -> InstalledProcess:
        path = installed_prefix / 'lib' / PACKAGE / executable
        if not os.access(path, os.X_OK):
            pytest.fail(f'no executable {path}', pytrace=False)
        full_env = dict(ros_env)
        full_env.update(env or {})
        proc = InstalledProcess([str(path), *args], full_env, cwd or tmp_path, tmp_path / 'proc-logs')
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop(timeout_s=10.0)


def _wait_until(predicate, timeout_s: float, what: str = 'condition', interval_s: float = 0.02):
    """Poll predicate() until it returns a truthy value (returned) or fail the test after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            pytest.fail(f'timed out after {timeout_s} s waiting for {what}', pytrace=False)
        time.sleep(interval_s)


@pytest.fixture
def wait_until():
    return _wait_until
