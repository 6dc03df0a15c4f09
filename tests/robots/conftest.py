"""Shared fixtures: the default cell, built once per test session."""

import pytest

import robots


@pytest.fixture(scope="session")
def cell() -> robots.CellModel:
    return robots.load_cell()


@pytest.fixture(scope="session")
def mj_model(cell):
    import mujoco

    return mujoco.MjModel.from_xml_string(cell.mjcf())
