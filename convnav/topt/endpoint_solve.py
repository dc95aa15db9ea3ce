"""T-OPT with the end-point objective: solved from the paper cost's solution
(``Topt.solve`` calls ``solve_endpoint`` when no initial guess is given)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from convnav.planning import PlanningProblem
from convnav.topt.presets import ENDPOINT_GUESS_ITERATIONS
from convnav.topt.problem import Guess, Mode, Objective, ToptOptions, straight_line_guess
from convnav.topt.result import Status, ToptResult, with_effort


def solve_endpoint(topt: Any, start: ArrayLike, goal: ArrayLike, options: ToptOptions,
                   backend: str, method: str | None, goal_half_width: float) -> ToptResult:
    """The end-point objective from the paper cost's solution (same mode and bounds), a
    guess from which IPOPT converges where it often does not from the straight line (12
    pairs at w_max 0.03: 12 of 12 against 8). Without divergence constraints the guess
    solve stops after ENDPOINT_GUESS_ITERATIONS (only its geometry matters); when the
    guess or the solve from it fails, once more from the straight line."""
    cap = ENDPOINT_GUESS_ITERATIONS if options.mode is Mode.NONE else options.max_iter
    guess_options = replace(options, objective=Objective.CONVERGENT,
                            max_iter=min(options.max_iter, cap))
    paper = topt._solve(start, goal, guess_options, backend=backend, method=method,
                        goal_half_width=goal_half_width)
    usable = paper.feasible or (paper.status is Status.ITERATION_LIMIT
                                and bool(np.all(np.isfinite(paper.positions))))
    if paper.certificate is not None or not usable:
        return paper if paper.certificate is not None else _retry(
            topt, start, goal, options, backend, method, goal_half_width, [paper])
    warm = Guess(paper.positions, paper.velocities, paper.powers, "paper_cost_solution")
    res = topt._solve(start, goal, options, backend=backend, init=warm, method=method,
                      goal_half_width=goal_half_width)
    if res.feasible:
        return with_effort(res, [paper])
    return _retry(topt, start, goal, options, backend, method, goal_half_width, [paper, res])


def _retry(topt: Any, start: ArrayLike, goal: ArrayLike, options: ToptOptions,
           backend: str, method: str | None, goal_half_width: float,
           before: list[ToptResult]) -> ToptResult:
    """Once more from the straight line; the effort of ``before`` counted."""
    problem = PlanningProblem(topt.work, start, goal, goal_half_width)
    res = topt._solve(start, goal, options, backend=backend, method=method,
                      init=straight_line_guess(problem, options),
                      goal_half_width=goal_half_width)
    return with_effort(res, before)
