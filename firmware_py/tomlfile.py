"""Read a TOML file, or fail with one line naming the file and what is wrong with it."""
from __future__ import annotations

import tomllib
from pathlib import Path

__all__ = ["read_toml"]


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
