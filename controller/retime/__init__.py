"""Retiming: the same path of a trajectory file with the fastest timing that passes
check-trajectory (TOPP-RA on the quasi-static contact and water rows, then the pendulum's
verdict and local tightening), and the uniform slow-down a user would do by hand."""

from sloshless.controller.retime.path import RetimeError, TrajectoryPath
from sloshless.controller.retime.retimer import (
    RetimeOptions,
    RetimeResult,
    prefer_uniform,
    resolve_payload,
    retime,
    scaled,
    uniform_scaling,
)

__all__ = [
    "RetimeError",
    "RetimeOptions",
    "RetimeResult",
    "TrajectoryPath",
    "prefer_uniform",
    "resolve_payload",
    "retime",
    "scaled",
    "uniform_scaling",
]
