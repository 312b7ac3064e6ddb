"""The build backend: setuptools', asking for mypy (mypyc) only for a build that compiles the flight model.

A regular wheel (``pip install .``) compiles ``setup.py``'s modules with mypyc and needs mypy in its isolated
build environment; an editable install (``pip install -e .``) and a build with ``UAVPLAN_PURE_PYTHON=1`` never
compile, so they do not install mypy (tens of MB) for nothing.  Everything else is ``setuptools.build_meta``.
"""

from __future__ import annotations

import os

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403 — the PEP 517 / 660 hooks this module does not change

MYPY = "mypy>=1.11,<3"


def _pure_requested() -> bool:
    return os.environ.get("UAVPLAN_PURE_PYTHON", "").strip().lower() in ("1", "true", "yes", "on")


def get_requires_for_build_wheel(config_settings=None) -> list[str]:
    extra = [] if _pure_requested() else [MYPY]
    return [*_setuptools.get_requires_for_build_wheel(config_settings), *extra]


def get_requires_for_build_editable(config_settings=None) -> list[str]:
    return list(_setuptools.get_requires_for_build_editable(config_settings))


def get_requires_for_build_sdist(config_settings=None) -> list[str]:
    return list(_setuptools.get_requires_for_build_sdist(config_settings))
