"""The code's shape: no class longer than MAX_CLASS_LINES, in the package or the benchmark scripts.

A class that grows past it has taken on a second job: split the job out into a part of its own (as the sim
node's parts are, docs/architecture.md) rather than squeezing lines.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO_ROOT = Path(__file__).resolve().parents[1]
MAX_CLASS_LINES = 300


def class_lengths(source: str, filename: str = '<source>') -> list[tuple[str, int, int]]:
    """(qualified name, first line, length in lines) of every class in `source`, nested ones included."""
    found = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                name = f'{prefix}{child.name}'
                found.append((name, child.lineno, child.end_lineno - child.lineno + 1))
                visit(child, f'{name}.')
            else:
                visit(child, prefix)

    visit(ast.parse(source, filename=filename), '')
    return found


def test_class_lengths_counts_from_the_class_line_to_its_last_line():
    source = 'class Small:\n    x = 1\n\n\ndef f():\n    class Inner:\n' + '        y = 2\n' * 3
    assert class_lengths(source) == [('Small', 1, 2), ('Inner', 6, 4)]


def test_no_class_is_longer_than_the_limit():
    offenders = []
    for folder in ('catenary_ros', 'bench'):
        for path in sorted((REPO_ROOT / folder).rglob('*.py')):
            for name, line, length in class_lengths(path.read_text(), str(path)):
                if length > MAX_CLASS_LINES:
                    offenders.append(f'{path.relative_to(REPO_ROOT)}:{line}: {name} has {length} lines')
    assert not offenders, (f'classes longer than {MAX_CLASS_LINES} lines (split a job out of each):\n'
                           + '\n'.join(offenders))
