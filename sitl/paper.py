"""The numbers printed in Mendes et al., ICEUBI 2017, as shipped in ``sitl/data/paper_reference.toml``.

- ``load()`` returns the parsed table (matrices as nested lists, polynomials highest power first).
The file is a copy of the paper's figures; nothing here reads anything outside the package.
"""
from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources

__all__ = ["load"]


@lru_cache(maxsize=1)
def load() -> dict:
    """Parsed paper reference data (eqs. 9, 11, 12, 15, 16, 18; Table 1; thruster limits)."""
    with resources.files("sitl").joinpath("data/paper_reference.toml").open("rb") as f:
        return tomllib.load(f)
