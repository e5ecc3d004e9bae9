"""Servo IDs as a user writes them: `1,2,3` (a `+` also separates)."""

from __future__ import annotations

from controller.errors import ConfigError

MAX_ID = 252  # 253–255 are reserved; 254 is broadcast


def parse_ids(text: str, parameter: str = "ids") -> list[int]:
    try:
        ids = [int(x) for x in text.replace("+", ",").split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"{parameter} must be whole numbers separated by commas, "
                          f"got {text!r}") from None
    if not ids or any(not 0 <= i <= MAX_ID for i in ids) or len(set(ids)) != len(ids):
        raise ConfigError(f"{parameter} must be distinct numbers from 0 to {MAX_ID}, "
                          f"got {text!r}")
    return ids
