"""Read a TOML file, or fail with one line naming the file and what is wrong with it; replace one whole.

- ``read_toml(path, error)``: (text, document), or ``error`` with one line.
- ``write_atomic(path, text)``: the text written beside the file under a temporary name, then renamed over it,
  so a crash never leaves half a file (the parameter and mission stores).
"""
from __future__ import annotations

import os
import tomllib
from pathlib import Path

__all__ = ["read_toml", "write_atomic"]


def read_toml(path: Path, error: type[Exception]) -> tuple[str, dict]:
    """(text, document) of the TOML file ``path``; ``error("<path>: cannot read: ...")`` or
    ``error("<path>: not valid TOML: ...")`` when it cannot be read or parsed."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read: {e.strerror if isinstance(e, OSError) else e}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML: {e}") from None


def write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` whole (a temporary file beside it, renamed over it); ``OSError`` as raised."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)
