"""An experiment's configuration: what runs, with which seeds, recorded in config.json."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, is_dataclass
from typing import Any

import numpy as np

from convnav.errors import ConvnavError, InvalidParameterError, check_integer, check_number
from convnav.hill import Hill, PaperHill, hill_from_spec
from convnav.methods import METHODS, check_method
from convnav.planners.presets import RRT_PRESETS
from convnav.scale import default_goal_half_width
from convnav.simulate import MAX_PARTICLES
from convnav.topt.presets import TOPT_PRESETS

FORMAT = "convnav-experiment/1"
CSV_COLUMNS = ["method", "trial", "start_x", "start_y", "goal_x", "goal_y", "success",
               "log_Ea", "log_Em", "J_accel", "time_s", "path_length", "goal_reached",
               "path_max_D_m", "path_contracting", "reason"]
# Methods whose constraint is D_m < 0: Table 1 gives their path-wise success beside the
# waypoint success the paper counts.
DM_METHODS = ("m5", "m6", "m7", "m5w", "m6w", "m7w", "m7b")
PARETO_RHO = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5)
PARETO_TRIALS = 20
FIGURE_RRT_SEEDS = 5  # B-RRT runs on trial 0 for Fig. 2 (seeds 1..5)


MAX_TRIALS = 100_000
MAX_JOBS = 256


class ExperimentError(ConvnavError):
    """An experiment cannot be run as asked (e.g. DIR holds a different experiment)."""


def _jsonable(x: Any) -> Any:
    if is_dataclass(x) and not isinstance(x, type):
        return {k: _jsonable(v) for k, v in asdict(x).items()}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if hasattr(x, "value"):
        return x.value
    return x


def preset_parameters(method: str) -> dict[str, Any]:
    """The preset's options of ``method`` as a JSON-ready object ({} for the straight line)."""
    if method == "m3s":
        return {"rrt": preset_parameters("m3"), "topt": preset_parameters("m2")}
    opts = TOPT_PRESETS.get(method) or RRT_PRESETS.get(method)
    if opts is None:
        return {}
    out = dict(_jsonable(opts))
    if "dm" not in (out.get("mode"), out.get("constraint")):
        out.pop("contraction", None)  # applies to D_m < 0 only
    if out.get("star_extension") == "nearest" and out.get("rewire") is True:
        # RRT*'s behaviour before these options existed: recorded as before, so that
        # stored experiment folders stay resumable
        out.pop("star_extension")
        out.pop("rewire")
    if out.get("objective") not in (None, "endpoint"):
        for key in ("endpoint_max", "endpoint_det"):  # weights of the end-point cost only
            out["weights"].pop(key, None)
    return out


@dataclass(frozen=True)
class ExperimentConfig:
    """What an experiment runs: trials, seed, methods, particles, radius, extras."""

    trials: int = 200
    seed: int = 0
    methods: tuple[str, ...] = METHODS
    particles: int = 40
    radius: float | None = None  # None: the hill's default goal half width (0.05 on the paper's)
    extras: bool = True  # the Pareto sweep and Fig. 2's extra B-RRT runs
    hill: Mapping[str, Any] | None = None  # a hill spec; None: the paper hill
    # the pairs' distance range off the paper hill (fractions of the map's smaller side);
    # None: convnav.trials.DEFAULT_DISTANCE
    distance: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        check_integer("trials", self.trials, low=1, high=MAX_TRIALS)
        check_integer("seed", self.seed, low=0, high=2**63 - 1)
        check_integer("particles", self.particles, low=3, high=MAX_PARTICLES)
        if not self.methods:
            raise InvalidParameterError("methods: at least one method is needed")
        for m in self.methods:
            check_method(m)
        if len(set(self.methods)) != len(self.methods):
            raise InvalidParameterError(f"methods: repeated in {','.join(self.methods)}")
        spec = dict(self.hill) if self.hill is not None else PaperHill().spec()
        object.__setattr__(self, "hill", spec)
        if self.distance is not None:
            if not isinstance(self.distance, tuple | list) or len(self.distance) != 2:
                raise InvalidParameterError(f"distance: [low, high], two numbers, got "
                                            f"{self.distance!r}")
            lo, hi = (check_number("distance", v, low=0.0, strict=False)
                      for v in self.distance)
            if not (lo < hi and spec.get("kind") != "paper"):
                raise InvalidParameterError(
                    f"distance: [low, high] with 0 <= low < high, for a grid or DEM hill "
                    f"(the paper hill's pairs are uniform on its map); got {list(self.distance)}"
                    f" on a {spec.get('kind')} hill")
            object.__setattr__(self, "distance", (lo, hi))
        if self.radius is None:
            object.__setattr__(self, "radius", default_goal_half_width(self.build_hill()))
        check_number("radius", self.radius, low=0.0, strict=True)

    def build_hill(self) -> Hill:
        """The experiment's hill (built once per process and spec)."""
        return hill_for(self.hill_spec)

    @property
    def hill_spec(self) -> dict[str, Any]:
        """The hill's spec (the paper hill's when none was given)."""
        assert self.hill is not None
        return dict(self.hill)

    def to_json(self) -> dict[str, Any]:
        """The config.json object that identifies this experiment in its folder."""
        return {"format": FORMAT, "trials": self.trials, "seed": self.seed,
                "methods": list(self.methods), "particles": self.particles,
                "radius": self.radius, "extras": self.extras,
                "hill": self.hill_spec,
                "pareto_rho": list(PARETO_RHO) if self.extras else [],
                "pareto_trials": PARETO_TRIALS, "figure_rrt_seeds": FIGURE_RRT_SEEDS,
                "parameters": {m: preset_parameters(m) for m in self.methods},
                **({} if self.distance is None else {"distance": list(self.distance)})}


_HILLS: dict[str, Hill] = {}


def hill_for(spec: Mapping[str, Any]) -> Hill:
    """The hill of a spec, built once per process (a DEM is read and fitted once)."""
    key = json.dumps(dict(spec), sort_keys=True)
    if key not in _HILLS:
        _HILLS[key] = hill_from_spec(dict(spec))
    return _HILLS[key]


def parse_methods(text: str) -> tuple[str, ...]:
    """``m1,m3,...``, ``all`` (the paper's 11) or ``all,m3s`` as a tuple of checked method
    names, in the order given."""
    names: list[str] = []
    for t in (t.strip() for t in text.split(",")):
        for n in (METHODS if t == "all" else (t,) if t else ()):
            if n not in names:
                names.append(check_method(n))
    return tuple(names)


def unit_seed(seed: int, trial: int, method: str) -> int:
    """The RRT seed of one (trial, method) cell, derived from the experiment seed."""
    index = (*METHODS, "straight").index(method)
    return int(np.random.SeedSequence([seed, trial, index]).generate_state(1)[0])
