"""Simulators behind one contract: the kinematic point (the paper's) and the MuJoCo arm."""

from __future__ import annotations

from typing import Any

from armbench.errors import UnknownNameError
from armbench.sim.base import Outcome, Simulator, TrialSetup, setup_trial
from armbench.sim.kinematic import KinematicSimulator

__all__ = [
    "SIMULATORS",
    "KinematicSimulator",
    "Outcome",
    "Simulator",
    "TrialSetup",
    "get_simulator",
    "setup_trial",
]

SIMULATORS = ("kinematic", "arm")


def get_simulator(name: str | Simulator = "kinematic", **options: Any) -> Simulator:
    """A simulator by name (``kinematic`` or ``arm``), or the given instance unchanged.

    Args:
        name: the simulator.
        **options: for ``arm``: ``embodiment``, ``ik`` and embodiment overrides; ignored (when
            None) for ``kinematic``.
    """
    if isinstance(name, Simulator):
        return name
    if name == "kinematic":
        return KinematicSimulator()
    if name == "arm":
        from armbench.sim.arm import ArmSimulator

        return ArmSimulator(**{k: v for k, v in options.items() if v is not None})
    raise UnknownNameError("simulator", name, SIMULATORS)
