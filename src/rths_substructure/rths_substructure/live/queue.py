"""The live view's bounded queue: producers never wait, a full queue drops and counts."""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

from rths_substructure.live.config import LiveError

T = TypeVar('T')


class DropQueue(Generic[T]):
    """A bounded queue that never blocks: when full, :meth:`offer` drops and counts.

    Made for one consumer (:meth:`drain`) and producers that must never wait: ``offer`` is a
    length check and a ``deque.append`` (atomic in CPython), no lock. With several producers
    the queue may hold one item per producer beyond ``capacity``, and a drop may go uncounted
    in a rare race; the count is for the viewer, never for the record.

    Args:
        capacity: Items held at most (about).

    Raises:
        LiveError: ``capacity`` below 1.

    """

    def __init__(self, *, capacity: int) -> None:
        if capacity < 1:
            msg = f'queue capacity must be at least 1, got {capacity}'
            raise LiveError(msg)
        self.capacity = capacity
        self.dropped = 0
        self.offered = 0
        self._items: deque[T] = deque()

    def __len__(self) -> int:
        return len(self._items)

    def offer(self, item: T) -> bool:
        """Queue ``item`` if there is room, else drop it; never blocks, never raises.

        Returns:
            Whether it was queued.

        """
        self.offered += 1
        if len(self._items) >= self.capacity:
            self.dropped += 1
            return False
        self._items.append(item)
        return True

    def drain(self, limit: int | None = None) -> list[T]:
        """Take what is queued (at most ``limit`` items), oldest first."""
        out: list[T] = []
        items = self._items
        count = len(items) if limit is None else min(limit, len(items))
        for _ in range(count):
            out.append(items.popleft())
        return out
