"""The paper's T-OPT methods (sec. 3.1) as named option presets.

| preset | paper method | p | constraint | objective |
|---|---|---|---|---|
| m1 | 1 T-OPT shortest | 1 | none | path term only |
| m2 | 2 T-OPT uncon | [0, 2] | none | cost (19) |
| m5 | 5 T-OPT Dm<0 | [0, 2] | D_m < 0 (22) | cost (19) |
| m8 | 8 T-OPT Da<0 | [0, 2] | D_a < 0 (23) | cost (19) |
| m9 | 9 T-OPT Da<0 | 1 | D_a < 0 (23) | cost (19) |
| m5w | 5, the paper's check | [0, 2] | D_m < 0 at the waypoints only | cost (19) |
| m2e | beyond the paper | [0, 2] | none | end-point spread (``objective="endpoint"``) |
| m8e | beyond the paper | [0, 2] | D_a < 0 (23) | end-point spread |

m5 requires D_m < 0 along the whole executed path (``contraction="path"``, see
``convnav.topt.problem``); m5w is the paper's waypoint-only reading.

All use the paper's weights (sigma 30, nu 2, gamma 1e5, rho 1e4, epsilon 1), eta = 0.05 and
convnav's default grid (N = 50, dt = 50 s).
"""

from __future__ import annotations

from convnav.contraction import ContractionCheck
from convnav.errors import InvalidParameterError
from convnav.topt.problem import Mode, Objective, ToptOptions, Weights

TOPT_PRESETS: dict[str, ToptOptions] = {
    "m1": ToptOptions(objective=Objective.SHORTEST, p_fixed=1.0),
    "m2": ToptOptions(mode=Mode.NONE),
    "m5": ToptOptions(mode=Mode.DM),
    "m8": ToptOptions(mode=Mode.DA),
    "m9": ToptOptions(mode=Mode.DA, p_fixed=1.0),
    "m5w": ToptOptions(mode=Mode.DM, contraction=ContractionCheck.WAYPOINTS),
    # w_max 0.0165 for m2e, chosen on the 200 trials of seed 0 (docs/experiment.md): the largest
    # E_m drop whose mean path length stays within 1.1x m2's; m8e keeps the default 0.02.
    "m2e": ToptOptions(mode=Mode.NONE, objective=Objective.ENDPOINT,
                       weights=Weights(endpoint_max=0.0165)),
    "m8e": ToptOptions(mode=Mode.DA, objective=Objective.ENDPOINT),
}

TOPT_DESCRIPTIONS = {
    "m1": "T-OPT shortest path, p = 1",
    "m2": "T-OPT unconstrained, p in [0, 2]",
    "m5": "T-OPT with D_m < 0, p in [0, 2]",
    "m8": "T-OPT with D_a < 0, p in [0, 2]",
    "m9": "T-OPT with D_a < 0, p = 1",
    "m5w": "T-OPT with D_m < 0 at the waypoints only (the paper's check)",
    "m2e": "T-OPT unconstrained, end-point spread objective, p in [0, 2]",
    "m8e": "T-OPT with D_a < 0, end-point spread objective, p in [0, 2]",
}

# Iterations of the paper-cost solve that seeds the end-point objective when no divergence
# constraint applies (mode none). Median m2e time on 60 pairs (seed 5): 0.380 s converged,
# 0.314 s capped at 20, mean log E_m -0.256 / -0.265, 60 of 60 successes each; on the
# experiment's 200 trials, m2e's median time / m2's 3.44 -> 2.99. Under D_a < 0 the cut-off
# iterate is a worse guess: m8e lower than m10 in 60.3% (Wilcoxon p 0.032) of paired trials
# converged, 59.3% (p 0.062) capped; so m8e's guess solve runs to convergence.
ENDPOINT_GUESS_ITERATIONS = 20
PHASE1_MAX_ITER = 400


def topt_preset(name: str) -> ToptOptions:
    """The options of a paper method preset."""
    try:
        return TOPT_PRESETS[name]
    except KeyError:
        raise InvalidParameterError(
            f"unknown T-OPT preset {name!r}; known: {sorted(TOPT_PRESETS)}"
        ) from None
