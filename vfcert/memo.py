"""Results computed once per process and reused: small bounded memos keyed on every input.

A study asks the same gain-independent questions once per gain set (the sampled supremum of
``|n|/|e_e|`` at a level, the biased equilibrium of a calibration error, the first-order
directions of a pose), and a search asks some of its own again. A :class:`Memo` answers the
repeat from memory. Its key is built by :func:`key` from *everything* the result depends on:
arrays by dtype, shape and bytes, floats by their exact bits (``-0.0`` is not ``0.0``), so
two inputs share an entry only when they are equal bit for bit.

Memos are bounded (the oldest entry goes first) and thread-safe; a cached value is shared, so
what a memo hands out is immutable or copied by the caller's wrapper.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

__all__ = ["Memo", "key", "clear_all"]

_ALL: list = []


def key(*parts: Any) -> tuple:
    """A hashable key equal for two argument lists only when they are equal bit for bit.

    Arrays (and lists or tuples of numbers) become ``(dtype, shape, bytes)``; floats their
    ``hex()``; ``None``, ints, bools and strings stay themselves; tuples and lists of other
    things are keyed item by item.
    """
    return tuple(_part(p) for p in parts)


def _part(p):
    if p is None or isinstance(p, (bool, np.bool_, str)):
        return (type(p).__name__, p if not isinstance(p, np.bool_) else bool(p))
    if isinstance(p, (int, np.integer)):
        return ("int", int(p))
    if isinstance(p, (float, np.floating)):
        return ("float", float(p).hex())
    if isinstance(p, np.ndarray):
        a = np.ascontiguousarray(p)
        return ("array", a.dtype.str, a.shape, a.tobytes())
    if isinstance(p, (tuple, list)):
        try:
            a = np.asarray(p)
        except (ValueError, TypeError):
            a = None
        if a is not None and a.dtype.kind in "biuf":
            return ("seq", _part(a))
        return ("items", tuple(_part(x) for x in p))
    raise TypeError(f"no memo key for a {type(p).__name__}")


class Memo:
    """A bounded, thread-safe memo: ``memo.get(key, compute)``.

    Parameters
    ----------
    size : int
        Entries kept; the oldest is dropped first.
    """

    def __init__(self, size: int = 256):
        self._size = int(size)
        self._data: dict = {}
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0
        _ALL.append(self)

    def get(self, k: tuple, compute: Callable[[], Any]) -> Any:
        """The value stored under ``k``, or ``compute()`` stored there first."""
        with self._lock:
            if k in self._data:
                self.hits += 1
                return self._data[k]
        value = compute()  # outside the lock: a computation may use other memos
        with self._lock:
            self.misses += 1
            if k not in self._data:
                while len(self._data) >= self._size:
                    self._data.pop(next(iter(self._data)))
                self._data[k] = value
            return self._data[k]

    def clear(self) -> None:
        with self._lock:
            self._data.clear()
            self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._data)


def clear_all() -> None:
    """Empty every memo of the process (the tests compare cached with fresh results)."""
    for m in _ALL:
        m.clear()
