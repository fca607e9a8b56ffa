import pytest

from wbmpc.model.robot import load_robot


@pytest.fixture(scope="session")
def mabi():
    return load_robot("mabi_mobile")


@pytest.fixture(scope="session")
def ur5():
    return load_robot("ur5_diffdrive")
