"""Shared fixtures: built models are cached per session (compiling costs ~10 ms each)."""

from __future__ import annotations

import functools
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@functools.cache
def built(name: str, scale: float | None = None):
    from sim.variants import build_variant

    return build_variant(name, scale=scale)


@pytest.fixture(params=["tail", "biped"])
def variant(request):
    return built(request.param)
