"""Assembling one simulated state from several topics by header stamp (for the controller).

The sim publishes the parts of a state (contact force, panhead position, joint states) on separate topics with
the same header stamp. Each topic arrives in order, but the topics are independent streams, so the parts of a
state can arrive interleaved with those of the next one. The assembler releases complete states strictly in
stamp order, which keeps a controller's memory (filters, integrals, the learned table) a function of the state
sequence alone, whatever the arrival timing. A state whose missing part can no longer come (that part's topic
has already delivered a later stamp: the message was dropped by a keep-last queue) is dropped and counted, so
one lost message cannot block the stream. Stamps going back in time (the sim was reset) discard the half-
assembled states of the old run.

Pure logic, no ROS.
"""
from __future__ import annotations

from typing import Any, Iterable


class StateAssembler:
    def __init__(self, parts: Iterable[str]):
        self.parts = frozenset(parts)
        self.dropped = 0
        self._pending: dict[int, dict[str, Any]] = {}
        self._latest: dict[str, int] = {}

    def set_parts(self, parts: Iterable[str]) -> None:
        """Change which parts make a complete state; half-assembled states are discarded."""
        self.parts = frozenset(parts)
        self._pending.clear()
        self._latest.clear()

    def add(self, part: str, stamp_ns: int, value: Any) -> None:
        if part not in self.parts:
            return
        latest = self._latest.get(part)
        if latest is not None and stamp_ns < latest:
            # time went back on this topic: the sim was reset. Drop what belongs to the old run.
            for stamp in [s for s in self._pending if s > stamp_ns]:
                del self._pending[stamp]
            self._latest = {p: min(t, stamp_ns) for p, t in self._latest.items()}
        self._latest[part] = stamp_ns
        self._pending.setdefault(stamp_ns, {})[part] = value

    def ready(self) -> list[tuple[int, dict[str, Any]]]:
        """Complete states, oldest first, removed from the buffer."""
        out = []
        for stamp in sorted(self._pending):
            have = self._pending[stamp]
            missing = self.parts - have.keys()
            if not missing:
                out.append((stamp, self._pending.pop(stamp)))
            elif any(self._latest.get(p, -1) > stamp for p in missing):
                del self._pending[stamp]            # its missing part was lost: it will never complete
                self.dropped += 1
            else:
                break                               # wait for it: later states must not overtake it
        return out

    @property
    def pending(self) -> int:
        return len(self._pending)
