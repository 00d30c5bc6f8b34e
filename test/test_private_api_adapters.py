"""Private APIs of mcap, rclpy and scipy: only in a module whose name ends in `_adapter.py`, each adapter's private
path still holding on the installed version (a failure here means: port the adapter, or let it fall back), and
its public fallback working.
"""
from __future__ import annotations

import ast
import io
import re
import time
from importlib.metadata import version
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
LIBRARIES = ('mcap', 'mcap_ros2', 'rclpy', 'scipy')
#: modules that are internal although their names have no leading underscore
INTERNAL_MODULES = ('rclpy.impl',)
#: private uses known and owned elsewhere, each to be removed here once moved into an adapter
KNOWN: dict = {}
_MANGLED = re.compile(r'^_[A-Za-z]\w*?__\w+$')


def _is_private_module(name: str) -> bool:
    parts = name.split('.')
    return parts[0] in LIBRARIES and (any(p.startswith('_') for p in parts[1:])
                                      or any(name == m or name.startswith(m + '.') for m in INTERNAL_MODULES))


def private_uses(source: str, filename: str = '<source>') -> list[tuple[int, str]]:
    """(line, what) of each use of a private API of LIBRARIES in `source`: an import of a private or internal
    module or name, an underscore attribute of an imported library module, a name-mangled attribute
    (`_Writer__x`) of a class the file does not define."""
    tree = ast.parse(source, filename=filename)
    own_classes = {node.name for node in ast.walk(tree) if isinstance(node, ast.ClassDef)}
    library_aliases: set[str] = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split('.')[0] in LIBRARIES:
                    library_aliases.add(alias.asname or alias.name.split('.')[0])
                    if _is_private_module(alias.name):
                        found.append((node.lineno, f'import {alias.name}'))
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            if node.module.split('.')[0] not in LIBRARIES:
                continue
            for alias in node.names:
                full = f'{node.module}.{alias.name}'
                library_aliases.add(alias.asname or alias.name)
                if _is_private_module(full) or (alias.name.startswith('_') and not alias.name.startswith('__')):
                    found.append((node.lineno, f'from {node.module} import {alias.name}'))
        elif isinstance(node, ast.Attribute):
            if (isinstance(node.value, ast.Name) and node.value.id in library_aliases
                    and node.attr.startswith('_') and not node.attr.startswith('__')):
                found.append((node.lineno, f'{node.value.id}.{node.attr}'))
            elif _MANGLED.match(node.attr) and node.attr[1:].split('__')[0] not in own_classes:
                found.append((node.lineno, node.attr))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and _MANGLED.match(node.value):
            if node.value[1:].split('__')[0] not in own_classes:
                found.append((node.lineno, repr(node.value)))
    return sorted(found)


def _sources() -> list[Path]:
    return sorted((REPO_ROOT / 'catenary_ros').rglob('*.py')) + sorted((REPO_ROOT / 'bench').glob('*.py'))


def test_no_private_api_outside_an_adapter():
    offending = []
    for path in _sources():
        rel = path.relative_to(REPO_ROOT).as_posix()
        if path.name.endswith('_adapter.py'):
            continue
        uses = [f'{rel}:{line}: {what}' for line, what in private_uses(path.read_text(), rel)]
        if rel in KNOWN:
            uses = [u for u in uses if KNOWN[rel] not in u]
        offending += uses
    assert not offending, 'private APIs belong in a *_adapter.py module:\n' + '\n'.join(offending)


def test_the_scan_sees_private_imports_attributes_and_mangled_names():
    source = (
        'import scipy.sparse as sp\n'
        'from scipy.sparse import _sparsetools, csr_matrix\n'
        'from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy\n'
        'from mcap.writer import Writer\n'
        'import numpy as np\n'
        'class Mine:\n'
        '    def f(self):\n'
        '        sp._sparsetools.csr_matvec\n'
        '        self._Writer__chunk_builder\n'
        "        getattr(self, '_Writer__statistics')\n"
        '        self._Mine__own\n'
        '        np._core\n'
        '        sp.csr_matrix\n'
    )
    assert private_uses(source) == [
        (2, 'from scipy.sparse import _sparsetools'),
        (3, 'from rclpy.impl.implementation_singleton import rclpy_implementation'),
        (8, 'sp._sparsetools'), (9, '_Writer__chunk_builder'), (10, "'_Writer__statistics'")]


# -- mcap: recording/_mcap_adapter.py ----------------------------------------------------------------------------
def test_mcap_private_writer_api_holds():
    from mcap.writer import Writer

    from catenary_ros.recording import _mcap_adapter
    assert _mcap_adapter.private_api_holds(Writer(io.BytesIO())), (
        f'mcap {version("mcap")}: its Writer no longer has the internals recording/_mcap_adapter.py uses '
        f'(written for mcap {_mcap_adapter.TESTED_MCAP_VERSION}); the recorder falls back to add_message(), '
        'about 3 us per message: port the adapter or pin mcap')


def _fast_steps(steps: int = 300) -> tuple[tuple, list]:
    """The fast topics and their CDR bytes per step, serialized once (rclpy leaves padding bytes undefined)."""
    from rclpy.serialization import serialize_message

    from recording_samples import make_message, topic_types
    fast = tuple(t for t in topic_types() if t not in ('/catenary/wire_profile', '/diagnostics'))
    return fast, [[serialize_message(make_message(t, k, k * 1_000_000)) for t in fast] for k in range(steps)]


def _record(path: Path, fast: tuple, steps: list) -> tuple[bool, bytes]:
    from catenary_ros.recording.writer import McapRecorder, RecorderOptions
    from recording_samples import qos, topic_types
    types = topic_types()
    rec = McapRecorder(str(path), RecorderOptions(background=False, flush_interval_s=3600.0))
    for topic, cls in types.items():
        rec.register(topic, cls, qos(100))
    for k, datas in enumerate(steps):
        rec.write_many(fast, datas, k * 1_000_000)
        if k == 150:
            rec.flush()            # two chunks, the boundary in the same place on both paths
    fast_path = rec._files.writer.fast
    rec.close()
    return fast_path, path.read_bytes()


def test_mcap_public_fallback_writes_the_same_file(tmp_path, monkeypatch):
    pytest.importorskip('rclpy')
    from catenary_ros.recording import _mcap_adapter
    fast, steps = _fast_steps()
    private, private_bytes = _record(tmp_path / 'private.mcap', fast, steps)
    monkeypatch.setattr(_mcap_adapter, 'USE_PRIVATE_API', False)
    public, public_bytes = _record(tmp_path / 'public.mcap', fast, steps)
    assert (private, public) == (True, False)
    assert len(public_bytes) > 10_000 and public_bytes == private_bytes


# -- rclpy: nodes/_rclpy_adapter.py ------------------------------------------------------------------------------
def test_rclpy_private_wait_set_holds():
    pytest.importorskip('rclpy')
    from catenary_ros.nodes import _rclpy_adapter
    assert _rclpy_adapter.private_api_holds(), (
        f'rclpy {version("ros-rclpy")}: its C extension has no WaitSet as nodes/_rclpy_adapter.py uses it '
        f'(written for rclpy {_rclpy_adapter.TESTED_RCLPY_VERSION}); the StepLoop falls back to polling: '
        'port the adapter')


def test_rclpy_private_parameter_overrides_hold():
    rclpy = pytest.importorskip('rclpy')
    from catenary_ros.nodes import _rclpy_adapter
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-p', 'sped_kmh:=200.0'])
    try:
        node = rclpy.create_node('overrides_probe', context=context)
        given = _rclpy_adapter.parameter_overrides(node)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert 'sped_kmh' in given, (
        f'rclpy {version("ros-rclpy")}: Node._parameter_overrides no longer holds the values given to a node '
        f'(nodes/_rclpy_adapter.py, written for rclpy {_rclpy_adapter.TESTED_RCLPY_VERSION}); misspelt '
        'parameters go unwarned: port parameter_overrides()')
    assert _rclpy_adapter.parameter_overrides(object()) == {}        # the fallback: no warnings, no error
    assert _rclpy_adapter.rcl_error().__name__ == 'RCLError' and issubclass(_rclpy_adapter.rcl_error(), RuntimeError)


def test_the_step_loop_takes_the_fallback_where_the_wait_set_is_gone(monkeypatch):
    pytest.importorskip('rclpy')
    from catenary_ros.nodes import _rclpy_adapter
    assert isinstance(_rclpy_adapter.subscription_waiter(object()), _rclpy_adapter.WaitSetWaiter)
    monkeypatch.setattr(_rclpy_adapter, '_implementation', lambda: None)
    assert not _rclpy_adapter.private_api_holds()
    assert isinstance(_rclpy_adapter.subscription_waiter(object()), _rclpy_adapter.PollingWaiter)


@pytest.mark.parametrize('waiter_name', ['WaitSetWaiter', 'PollingWaiter'])
def test_the_executor_never_takes_a_step_loop_subscription_and_the_waiter_wakes_on_its_message(waiter_name):
    rclpy = pytest.importorskip('rclpy')
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    from catenary_ros.nodes import _rclpy_adapter
    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.step_loop import StepLoopGroup

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('step_loop_test', context=context)
        called = []
        sub = node.create_subscription(Float64, 'step_loop_test_topic', called.append, 10,
                                       callback_group=StepLoopGroup())
        pub = node.create_publisher(Float64, 'step_loop_test_topic', 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        waiter = getattr(_rclpy_adapter, waiter_name)(context)
        assert waiter.wait([], 0.0) is False                 # nothing to wait on: a plain sleep
        if waiter_name == 'WaitSetWaiter':
            assert waiter.wait([sub], 0.0) is False          # nothing sent yet
        deadline = time.monotonic() + 10.0
        while sub.get_publisher_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        pub.publish(Float64(data=1.5))
        taken = []
        while not taken and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.0)              # an executor pass: it must not take the message
            if waiter.wait([sub], 0.05):
                taken = [msg.data for msg in m.take_waiting(sub)]
        assert taken == [1.5]
        assert called == []
        if waiter_name == 'WaitSetWaiter':
            assert waiter.wait([sub], 0.0) is False          # taken: the subscription is no longer ready
        waiter.close()
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
