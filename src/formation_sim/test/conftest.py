"""Shared fixtures: paths to the package's worlds and maps in the source tree."""
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1]
WORLDS = PKG / 'worlds'
MAPS = PKG / 'maps'
SHIPPED = ['office_door', 'office_door_closed', 'office_door_closed_short', 'office_door_opens', 'loop_250m',
           'loop_250m_box']


@pytest.fixture(scope='session')
def worlds_dir() -> Path:
    return WORLDS
