"""The configuration of a sweep: what it runs (hashed, so a resume can check it) and how.

Only what changes results is in the hash: methods, hyper-parameters, shapes, scenarios, trials,
simulators, embodiments, IK solvers, overrides, the physics' fingerprints (the composed MJCF of
each embodiment), seeds, the data set's fingerprint and the protocol version. Workers, batch size
and executor change how fast, never what.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

from armbench.errors import ConfigError
from armbench.scenarios import PROTOCOL_VERSION

__all__ = ["SimConfig", "SweepConfig"]


@dataclass(frozen=True)
class SimConfig:
    """One simulator set-up of a sweep: ``kinematic``, or ``arm`` with an embodiment and IK."""

    sim: str
    embodiment: str = ""
    ik: str = ""
    overrides: tuple[tuple[str, Any], ...] = ()

    def options(self) -> dict[str, Any]:
        """Keywords for :func:`armbench.sim.get_simulator`."""
        if self.sim == "kinematic":
            return {}
        return {"embodiment": self.embodiment, "ik": self.ik,
                "overrides": dict(self.overrides) or None}


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs. Validated on construction; written next to the results.

    Attributes:
        methods: method specs: registered names or ``module:Class`` (instances and classes given
            in Python are named by :func:`armbench.methods.method_name`).
        shapes: shape names.
        scenarios: scenario ids.
        trials: trials per scenario and shape.
        sims: the simulator set-ups.
        physics: each set-up's physics fingerprint (:meth:`armbench.sim.Simulator.fingerprint`).
        seeds: the seeds of the parameter draws.
        hyper: hyper-parameters per method name.
        fingerprint: the data set's fingerprint.
        data: where the data set was read from ("" for LASA).
        save_trajectories: also store every realized trajectory.
    """

    methods: tuple[str, ...]
    shapes: tuple[str, ...]
    scenarios: tuple[str, ...]
    trials: int
    sims: tuple[SimConfig, ...]
    physics: tuple[str, ...] = ()
    seeds: tuple[int, ...] = (0,)
    hyper: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    fingerprint: str = ""
    data: str = ""
    save_trajectories: bool = False
    protocol: str = field(default=PROTOCOL_VERSION)

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ConfigError(f"trials must be >= 1, got {self.trials}")
        for what, value in (("methods", self.methods), ("shapes", self.shapes),
                            ("scenarios", self.scenarios), ("simulators", self.sims),
                            ("seeds", self.seeds)):
            if not value:
                raise ConfigError(f"a sweep needs at least one of {what}")
            if len(set(value)) != len(value):
                raise ConfigError(f"{what} are listed twice: {', '.join(map(str, value))}")

    def hyper_for(self, method: str) -> dict[str, Any]:
        return dict(dict(self.hyper).get(method, ()))

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sims"] = [asdict(s) | {"overrides": dict(s.overrides)} for s in self.sims]
        d["hyper"] = {m: dict(h) for m, h in self.hyper}
        return d

    def digest(self) -> str:
        """A SHA-256 of everything that changes results (hex, 16 characters)."""
        d = self.as_dict()
        d.pop("save_trajectories")
        text = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def total(self) -> int:
        """How many trials the sweep holds."""
        return (len(self.methods) * len(self.shapes) * len(self.scenarios) * self.trials
                * len(self.sims) * len(self.seeds))
