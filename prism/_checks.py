"""Argument checks shared by the library's entry points (one rule, one message style)."""
from __future__ import annotations

import numpy as np

__all__ = ["is_number", "whole_number"]


def is_number(v) -> bool:
    """A real scalar (Python or NumPy int or float), not a bool."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def whole_number(v, name: str, least: int, where: str) -> int:
    """``v`` as an int: a whole number (an int, or a float with an integral value) of at least
    ``least``; else a ValueError naming ``where: name``."""
    if not is_number(v) or not np.isfinite(v) or v != int(v) or v < least:
        raise ValueError(f"{where}: {name} must be a whole number >= {least}, got {v!r}")
    return int(v)
