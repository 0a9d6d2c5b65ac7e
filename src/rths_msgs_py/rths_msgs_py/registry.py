"""The one registry mechanism of rths: items under unique names, in registration order.

The compensator types (:mod:`rths_compensator.registry`), the named plants and the plant-file
types (:mod:`rths_msgs_py.models.plants`, :mod:`rths_msgs_py.models.plant_files`) and the
analysis's metrics (:mod:`rths_substructure.analysis.segment_metrics`) are each a
:class:`Registry`, with the same rules: a name is taken once, :meth:`Registry.unregister`
returns what it removes and refuses a name that is not there, and asking for an unknown name
lists the registered ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Generic, TypeVar

T = TypeVar('T')


def _nothing_reserved(name: str) -> bool:
    return False


class Registry(Generic[T]):
    """Items of one kind under unique names, in registration order.

    Args:
        what: What an item is, for the messages (``compensator type``, ``plant``).
        field: The configuration field that names an item (``type``, ``plant``), which begins
            the message for an unknown name.
        name_of: An item's name.
        error: The error class of the registry's refusals.
        reserved: Names no item may take.
        items: The items registered from the start (the built-ins).

    """

    def __init__(
        self,
        *,
        what: str,
        field: str,
        name_of: Callable[[T], str],
        error: type[Exception],
        reserved: Callable[[str], bool] = _nothing_reserved,
        items: Iterable[T] = (),
    ) -> None:
        self._what = what
        self._field = field
        self._name_of = name_of
        self._error = error
        self._reserved = reserved
        self._items: dict[str, T] = {}
        for item in items:
            self.register(item)

    def register(self, item: T) -> T:
        """Add ``item``; return it.

        Raises:
            Exception: The registry's ``error``: the name is taken or reserved.

        """
        name = self._name_of(item)
        if name in self._items:
            msg = f'{name}: the name is taken (a {self._what} of this name is registered already)'
            raise self._error(msg)
        if self._reserved(name):
            msg = f'{name}: reserved name (taken by rths itself)'
            raise self._error(msg)
        self._items[name] = item
        return item

    def unregister(self, name: str) -> T:
        """Remove the item registered as ``name``; return it.

        Raises:
            Exception: The registry's ``error``: no item has that name.

        """
        try:
            return self._items.pop(name)
        except KeyError:
            msg = f'{name}: not registered (no {self._what} of this name)'
            raise self._error(msg) from None

    def get(self, name: str) -> T:
        """The item registered as ``name``.

        Raises:
            Exception: The registry's ``error``, listing the registered names.

        """
        try:
            return self._items[name]
        except KeyError:
            msg = (
                f'{self._field}: unknown {self._what} {name!r} '
                f'(choose from {", ".join(self._items)})'
            )
            raise self._error(msg) from None

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._items)

    def items(self) -> tuple[T, ...]:
        """The registered items, in registration order."""
        return tuple(self._items.values())

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[T]:
        return iter(list(self._items.values()))
