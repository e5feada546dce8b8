"""Shared fixtures of the NMPC tests: one robot model, one cup, one compiled controller config."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import default_model
from sloshless.controller.kinova_j2n6s300 import HOME_Q
from sloshless.controller.nmpc.dynamics import PredictionModel


@pytest.fixture(scope="session")
def robot():
    return default_model()


@pytest.fixture(scope="session")
def cup():
    return CupConfig()


@pytest.fixture(scope="session")
def model(robot, cup):
    return PredictionModel(robot, cup, substeps=4)


@pytest.fixture()
def home_q():
    return np.array(HOME_Q)
