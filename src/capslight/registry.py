"""A name -> class registry whose entries register themselves when their modules are imported (methods,
benchmarks): adding an entry is one module (listed in ``modules``) with a decorated class."""

from __future__ import annotations

import importlib

__all__ = ["Registry"]


class Registry:
    """``kind`` names the entries in errors; ``modules`` are imported (once) before any lookup."""

    def __init__(self, kind: str, modules: list[str]):
        self.kind, self.modules = kind, modules
        self._entries: dict[str, type] = {}

    def add(self, name: str, cls: type) -> type:
        if name in self._entries and self._entries[name] is not cls:
            raise ValueError(f"{self.kind} {name!r} is registered twice ({self._entries[name].__name__}, "
                             f"{cls.__name__})")
        self._entries[name] = cls
        return cls

    def _loaded(self) -> dict[str, type]:
        for mod in self.modules:
            importlib.import_module(mod)
        return self._entries

    def names(self) -> tuple[str, ...]:
        return tuple(self._loaded())

    def get(self, name: str) -> type:
        entries = self._loaded()
        if name not in entries:
            raise ValueError(f"{self.kind} {name!r} is not one of {tuple(entries)}")
        return entries[name]
