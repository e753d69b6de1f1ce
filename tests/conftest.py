"""Shared fixtures: the LASA library is loaded once per test session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def lasa():
    from armbench.data import load_dataset

    return load_dataset()
