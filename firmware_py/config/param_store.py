"""Persistent parameter storage (ArduPilot's ``AP_Param`` in EEPROM, PX4's parameter file), in a TOML file.

- The *defaults* are the table as configured at start-up: built-in defaults <- gains file <- ``--params FILE``
  <- ``--param`` / ``--rate`` / ``--controller``. The store file holds only the parameters whose values differ
  from them, as ``[GROUP] KEY = value`` (the ``--params`` format, so it can be read, edited and passed back).
- ``load()`` at start-up reads the file when it exists and sets its values, except those the command line gave
  (``--param`` is the most explicit layer); a file that cannot be read or holds a bad value is a ``ParamError``.
- From then on every accepted change (``ParamTable.on_change``: a PARAM_SET over MAVLink) is noted and the
  store is dirty; ``flush()`` writes it (the process calls it from a 1 Hz task and at shutdown), so a burst of
  sets costs one write and none is made in the control step.
- The file is replaced atomically: written beside it under a temporary name, then renamed over it.
- ``save()``, ``reload()``, ``reset()``: MAV_CMD_PREFLIGHT_STORAGE's PARAM_WRITE_PERSISTENT, PARAM_READ_PERSISTENT
  and reset to defaults (action 2, ``link/commands.py``).
- ``path=None``: no file (the default: simulation runs stay reproducible); ``reset()`` still restores the
  defaults.

Usage::

    store = ParamStore(params, "params-store.toml", keep=("CTL_TYPE",))   # after the command line is applied
    store.load()                                                          # start-up: stored values in
    ...                                                                   # PARAM_SET -> store.dirty
    store.flush()                                                         # 1 Hz task and shutdown
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable

from firmware_py.config.params import ParamError, ParamTable
from auv_common.tomlfile import write_atomic

__all__ = ["ParamStore", "check_store_path"]

_HEADER = "auv-firmware parameter store (values set at run time that differ from the start-up configuration)"


def check_store_path(path: str, option: str = "--param-store") -> None:
    """Refuse, with a ``ParamError`` naming ``option`` and the path, a store path that cannot be written (before
    anything starts)."""
    p = Path(path)
    if p.is_dir():
        raise ParamError(f"{option} {path}: is a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ParamError(f"{option} {path}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ParamError(f"{option} {path}: not writable")


class ParamStore:
    """The parameters set at run time, kept in a file across restarts (see the module docstring).

    Parameters
    ----------
    table : the parameter table, fully configured (its values now are the defaults)
    path : the store file, or None for no persistence
    keep : names the command line set: ``load()`` leaves them as they are (the file's value is kept in the file)
    """

    def __init__(self, table: ParamTable, path: str | None = None, keep: Iterable[str] = ()):
        self.table = table
        self.path = None if path is None else Path(path)
        self.defaults = table.values()
        self._keep = frozenset(keep)
        self._stored: dict[str, float] = {}       # what the file holds (or will, once flushed)
        self.dirty = False
        self.writes = 0
        self.write_errors = 0
        self.last_error = ""
        self._quiet = False                       # our own resets and reloads are not "changes"
        table.on_change(self._changed)

    # ----- start-up and MAVLink actions -----
    def load(self) -> list[str]:
        """Read the file (when it exists) and set its values, but not the ``keep`` ones; returns the names set."""
        if self.path is None or not self.path.exists():
            return []
        stored = self._read()
        self._stored = dict(stored)
        applied = [(n, v) for n, v in stored if n not in self._keep]
        self._set_all(applied)
        return [n for n, _ in applied]

    def reload(self) -> list[str]:
        """PARAM_READ_PERSISTENT: every parameter to its stored value, or its default when the file has none.

        Returns the names whose value changed. Raises ``ParamError`` (the table unchanged) when the file is bad.
        """
        if self.path is None:
            raise ParamError("no parameter store (start auv-firmware with --param-store FILE)")
        stored = dict(self._read()) if self.path.exists() else {}
        self._stored = stored
        changed = self._set_all([(n, stored.get(n, d)) for n, d in self.defaults.items()])
        self.dirty = False
        return changed

    def save(self) -> None:
        """PARAM_WRITE_PERSISTENT: write the file now. Raises ``OSError`` (the store stays dirty)."""
        if self.path is None:
            raise ParamError("no parameter store (start auv-firmware with --param-store FILE)")
        self._write()

    def reset(self) -> list[str]:
        """Reset to defaults (action 2): every parameter back to its default, the file emptied (when there is one).

        Returns the names whose value changed. An error writing the file leaves the store dirty (``flush``
        tries again) and is in ``last_error``.
        """
        changed = self._set_all(list(self.defaults.items()))
        self._stored.clear()
        self.dirty = True
        self.flush()
        return changed

    def flush(self) -> bool:
        """Write the file if anything changed since the last write; False when that write failed."""
        if not self.dirty or self.path is None:
            self.dirty = False
            return True
        try:
            self._write()
        except OSError as e:
            self.write_errors += 1
            self.last_error = f"parameter store {self.path}: {e.strerror or e}"
            return False
        return True

    @property
    def stored(self) -> dict[str, float]:
        """A copy of what the file holds (or will hold after the next write)."""
        return dict(self._stored)

    # ----- internals -----
    def _changed(self, name: str, value: float) -> None:
        if self._quiet:
            return
        d = self.defaults.get(name)
        if d is not None and (value == d or (math.isnan(value) and math.isnan(d))):
            self._stored.pop(name, None)
        else:
            self._stored[name] = value
        self.dirty = True

    def _set_all(self, pairs: list[tuple[str, float]]) -> list[str]:
        table = self.table
        changed = []
        self._quiet = True
        try:
            for name, v in pairs:
                if table.get(name) != v:
                    table.set(name, v)
                    changed.append(name)
        finally:
            self._quiet = False
        return changed

    def _read(self) -> list[tuple[str, float]]:
        try:
            return self.table.read_toml(self.path)
        except ParamError as e:
            raise ParamError(f"--param-store {e}") from None

    def _write(self) -> None:
        write_atomic(self.path, self.table.toml_text(self._stored, _HEADER))
        self.dirty = False
        self.writes += 1
        self.last_error = ""
