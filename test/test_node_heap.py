"""catenary_ros/nodes/heap.py: the malloc settings `sim` makes at start-up do what it relies on.

The mechanism behind the recording node's RSS growth, reduced to two buffers: once a large buffer has
been freed, glibc's dynamic mmap threshold rises past it, so the next large buffer comes from the heap
and, freed, stays resident (the trim threshold rose with it). With limit_heap_fragmentation() every
buffer from 128 KiB up is its own mapping and goes back to the system when freed. Each case runs in
a fresh interpreter, so the settings of one do not leak into the other."""
from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PATTERN = r'''
import sys
sys.path.insert(0, sys.argv[2])
from catenary_ros.nodes.heap import limit_heap_fragmentation

def rss_kib():
    for line in open('/proc/self/status'):
        if line.startswith('VmRSS:'):
            return int(line.split()[1])

applied = limit_heap_fragmentation() if sys.argv[1] == 'tuned' else None
first = b'x' * (16 << 20)
del first                        # (untuned: the threshold rises to 16 MiB)
base = rss_kib()
chunk = b'y' * (8 << 20)         # touched, like a packed chunk
del chunk
print(applied, rss_kib() - base)
'''

glibc = pytest.mark.skipif(platform.libc_ver()[0] != 'glibc', reason='glibc malloc settings')


def run_pattern(mode: str, **env) -> tuple[str, int]:
    """(what limit_heap_fragmentation() returned, 'None' if not called; KiB still resident)."""
    out = subprocess.run([sys.executable, '-c', PATTERN, mode, str(ROOT)], capture_output=True, text=True,
                         check=True, timeout=60, env=dict(os.environ, **env))
    applied, kib = out.stdout.split()
    return applied, int(kib)


@glibc
def test_a_freed_large_buffer_goes_back_to_the_system_with_the_settings_sim_makes():
    (_, untuned), (applied, tuned) = run_pattern('default'), run_pattern('tuned', CATENARY_MALLOC_DEFAULTS='')
    assert untuned > 6 * 1024, untuned       # most of the 8 MiB stays resident
    assert applied == 'True' and tuned < 1024, (applied, tuned)


@glibc
def test_catenary_malloc_defaults_keeps_glibc_defaults():
    applied, kib = run_pattern('tuned', CATENARY_MALLOC_DEFAULTS='1')
    assert applied == 'False' and kib > 6 * 1024, (applied, kib)


def test_peak_rss_is_the_processs_own_not_its_parents():
    """sim reports peak_rss_mb() as max_rss_mb: a node started by a large parent must not report the parent's
    size (ru_maxrss does: it counts the forked image up to the exec)."""
    import numpy as np
    ballast = np.ones(40_000_000)          # 320 MB in this (the parent) process, touched
    code = ('import sys, resource; sys.path.insert(0, sys.argv[1]); from catenary_ros.nodes.heap import peak_rss_mb;'
            'print(peak_rss_mb(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)')
    out = subprocess.run([sys.executable, '-c', code, str(ROOT)], capture_output=True, text=True, check=True,
                         timeout=60)
    own, rusage = (float(v) for v in out.stdout.split())
    assert ballast.sum() > 0
    if rusage < 300.0:
        pytest.skip("here ru_maxrss does not count the parent's image: nothing to tell apart")
    assert own < 100.0, (own, rusage)
