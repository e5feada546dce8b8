"""The water policy: a small MLP that carries the cup, stored as a ``.npz`` file.

The ``rl-water`` controller's network: it maps
:func:`controller.rl.water_task.water_observation` to the task's action (joint accelerations over
the servo's limits): ``tanh(W_k ... relu(W_1 x + b_1) ... + b_k)``. It is
trained with torch (:mod:`controller.rl.distill`), but its forward pass is three matrix products,
so inference runs in numpy: no torch at run time, a few microseconds a decision.

The file holds the layers (``w0, b0, w1, b1, ...``) and ``meta``: a JSON record with the task
(:class:`controller.rl.water_task.WaterTaskConfig`), the cup it was trained with, the training
settings and the command that made it.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sloshless.controller.rl.water_task import WaterTaskConfig

#: The shipped water policy, in ``controller/data/policies/``.
SHIPPED_WATER_POLICY = "water_carry_dagger.npz"


def shipped_water_policy_path() -> Path:
    """Path of the shipped water policy."""
    data = resources.files("sloshless.controller.data")
    return Path(str(data.joinpath("policies", SHIPPED_WATER_POLICY)))


class MlpPolicy:
    """A ReLU MLP with a tanh output, in numpy.

    Args:
        layers: ``[(W, b), ...]``, ``W`` of shape ``(out, in)``.
        meta: the provenance record (see the module).
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], meta: dict[str, Any]) -> None:
        if not layers:
            raise ValueError("layers: the network needs at least one layer")
        self.layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64))
                       for w, b in layers]
        self.meta = meta

    @property
    def n_inputs(self) -> int:
        """Length of the input vector."""
        return self.layers[0][0].shape[1]

    @property
    def n_outputs(self) -> int:
        """Length of the action."""
        return self.layers[-1][0].shape[0]

    @property
    def task(self) -> WaterTaskConfig:
        """The task the policy was trained on."""
        return WaterTaskConfig.model_validate(self.meta.get("task", {}))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The action for observation ``x`` (one vector or a batch)."""
        h = np.asarray(x, dtype=np.float64)
        if h.shape[-1] != self.n_inputs:
            raise ValueError(f"observation: expected {self.n_inputs} numbers, got {h.shape[-1]}")
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            h = np.tanh(h) if i == last else np.maximum(h, 0.0)
        return h

    def save(self, path: str | Path) -> None:
        """Write the ``.npz`` file."""
        arrays: dict[str, np.ndarray] = {}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"], arrays[f"b{i}"] = w.astype(np.float32), b.astype(np.float32)
        arrays["meta"] = np.array(json.dumps(self.meta, indent=1))
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> MlpPolicy:
        """Read a file written by :meth:`save`.

        Raises:
            FileNotFoundError: no such file.
            ValueError: the file is not a water policy.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"policy: no such file {path}")
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files or "w0" not in data.files:
                raise ValueError(f"{path}: not a water policy (no meta or layers)")
            meta = json.loads(str(data["meta"]))
            layers = []
            i = 0
            while f"w{i}" in data.files:
                layers.append((data[f"w{i}"], data[f"b{i}"]))
                i += 1
        return cls(layers, meta)
