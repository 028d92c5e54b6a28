"""Joint-state samples as columns, and the simulator's JSON payloads the analysis reads.

:class:`JointSamples` holds what the simulator publishes on ``joint_states`` at every tick:
(t, theta1, theta_H, theta1', theta_H', u1, u2). The parsers read the ``heel_strike`` and
``status`` (reset) events and the latched ``model_description``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker_analysis import virtual_gravity as vg
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.payloads import finite_number, json_object, json_value

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JointSamples:
    """Columns of joint-state samples (equal-length float arrays), in time order."""

    t: Array
    theta1: Array
    theta_h: Array
    dtheta1: Array
    dtheta_h: Array
    u1: Array
    u2: Array

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"JointSamples.{name} has {len(getattr(self, name))} values, t has {n}")

    @classmethod
    def from_rows(cls, rows: Iterable[Sequence[float]]) -> JointSamples:
        """From rows (t, theta1, theta_H, theta1', theta_H', u1, u2)."""
        a = np.asarray(list(rows), dtype=np.float64).reshape(-1, 7)
        return cls(*(np.ascontiguousarray(a[:, i]) for i in range(7)))

    @classmethod
    def empty(cls) -> JointSamples:
        return cls(*(np.zeros(0) for _ in range(7)))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def theta2(self) -> Array:
        out: Array = self.theta1 - self.theta_h
        return out

    @property
    def dtheta2(self) -> Array:
        out: Array = self.dtheta1 - self.dtheta_h
        return out

    def slice(self, start: int, stop: int) -> JointSamples:
        return JointSamples(*(np.array(getattr(self, n)[start:stop]) for n in _COLUMNS))

    def row(self, k: int) -> tuple[float, float, float, float, float, float, float]:
        return (
            float(self.t[k]),
            float(self.theta1[k]),
            float(self.theta_h[k]),
            float(self.dtheta1[k]),
            float(self.dtheta_h[k]),
            float(self.u1[k]),
            float(self.u2[k]),
        )

    def evaluate(self, model: WalkerModel) -> vg.VirtualGravity:
        """Per-sample virtual gravity of all samples (:func:`walker_analysis.virtual_gravity.evaluate`)."""
        return vg.evaluate(model, self.theta1, self.theta_h, self.dtheta1, self.dtheta_h, self.u1, self.u2)


_COLUMNS = ("t", "theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2")


def parse_heel_strike(text: str) -> float | None:
    """The strike time [s] from a ``heel_strike`` std_msgs/String JSON payload, or None.

    Accepted: ``{"time": t}``, ``{"t": t}``, ``{"stamp": t}`` or ``{"sim_time": t}`` with t in
    seconds, or a stamp object ``{"sec": s, "nanosec": ns}`` under any of these keys.
    """
    data = json_value(text)
    bare = finite_number(data)
    if bare is not None or isinstance(data, int | float):  # a bare number: finite or refused
        return bare
    if not isinstance(data, dict):
        return None
    for key in ("time", "t", "stamp", "sim_time"):
        value = data.get(key)
        try:
            if isinstance(value, dict) and "sec" in value:
                t = float(value["sec"]) + float(value.get("nanosec", 0)) * 1e-9
                return t if math.isfinite(t) else None
            if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
                return float(value)
        except (TypeError, ValueError, OverflowError):  # e.g. an integer too large for a float
            return None
    return None


MAX_STEP_NUMBER = 2**53  # an exact float: larger "step" numbers are not the simulator's


def parse_heel_strike_step(text: str) -> int | None:
    """The simulator's number of the heel strike (``"step"``: k for heel strike k since the start
    or the reset) from a ``heel_strike`` payload, or None (absent, not an integer in [1, 2^53])."""
    data = json_value(text)
    step = data.get("step") if isinstance(data, dict) else None
    if isinstance(step, int) and not isinstance(step, bool) and 1 <= step <= MAX_STEP_NUMBER:
        return step
    return None


def params_from_description(text_or_dict: str | dict[str, Any]) -> WalkerParameters:
    """The model of the simulator's ``model_description`` JSON (its WalkerParameters fields).

    The simulator adds run settings (rate, dt, mode, torque_limit, initial_state, ...) beside
    the model's fields; only the model's fields are read. Raises ValueError/TypeError if invalid.
    """
    try:
        data = json.loads(text_or_dict) if isinstance(text_or_dict, str) else text_or_dict
    except RecursionError:  # json's own error for deep nesting: the ValueError promised above
        raise ValueError("model_description nests deeper than JSON can be read") from None
    if not isinstance(data, dict):
        raise ValueError("model_description is not a JSON object")
    known = {f.name for f in fields(WalkerParameters)}
    return WalkerParameters.from_dict({k: v for k, v in data.items() if k in known})


def parse_reset(text: str) -> float | None:
    """The reset time [s] from a ``status`` std_msgs/String JSON payload ``{"event": "reset",
    "time": t, ...}`` (the stamp of the first joint state after the reset), or None for any
    other payload."""
    data = json_object(text)
    if data is None or data.get("event") != "reset":
        return None
    return finite_number(data.get("time"))
