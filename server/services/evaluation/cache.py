"""Parsed GT and prediction collections, kept in memory between evaluations."""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path


class CollectionCache:
    """A small thread-safe LRU of parsed collections keyed by folder. GT folders are content
    addressed and submission folders are written once, so entries never go stale."""

    def __init__(self, size: int = 4):
        self.size = size
        self._items: OrderedDict[str, object] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, folder: Path, role: str):
        from evaluator.formats import load_collection

        key = f"{role}:{Path(folder).resolve()}"
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        collection, report = load_collection(Path(folder), role=role)
        report.raise_if_errors()
        self.put(folder, role, collection)
        return collection

    def put(self, folder: Path, role: str, collection) -> None:
        key = f"{role}:{Path(folder).resolve()}"
        with self._lock:
            self._items[key] = collection
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


COLLECTIONS = CollectionCache()
