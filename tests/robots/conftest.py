"""Shared fixtures: the default cell, built once per test session."""

import mujoco
import pytest

import robots


@pytest.fixture(scope="session")
def cell() -> robots.CellModel:
    return robots.load_cell()


@pytest.fixture(scope="session")
def mj_model(cell):
    return mujoco.MjModel.from_xml_string(cell.mjcf())
