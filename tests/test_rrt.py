"""The RRT family: reproducibility, valid edges, constraints, RRT* monotonicity, replay,
failure evidence, bad parameters, and the compiled kernels against numpy references."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from convnav.hill import PaperHill
from convnav.planners.bias import LATTICE, bias_scale, curvature_rate
from convnav.planners.compiled import KERNEL_CODES, PATH_DM_CODE, CompiledKernels
from convnav.planners.presets import RRT_PLANNERS, rrt_preset
from convnav.planners.propagate import propagate, steer
from convnav.planners.rrt import Constraint, RrtOptions, StarExtension, unit_speed_divergence
from convnav.planners.search import plan_rrt
from convnav.scale import ScaledHill
from convnav.simulate import simulate
from tests.problems import PAPER

START, GOAL = (-1.5, 0.3), (-1.0, 0.9)


@pytest.fixture(scope="module")
def kernels() -> CompiledKernels:
    return CompiledKernels(PAPER)


def test_seeded_runs_are_reproducible(kernels: CompiledKernels) -> None:
    a = plan_rrt(PAPER, START, GOAL, rrt_preset("m3"), seed=7, kernels=kernels)
    b = plan_rrt(PAPER, START, GOAL, rrt_preset("m3"), seed=7, kernels=kernels)
    c = plan_rrt(PAPER, START, GOAL, rrt_preset("m3"), seed=np.random.default_rng(8),
                 kernels=kernels)
    assert a.found and b.found and c.found and a.plan and b.plan and c.plan
    # Identical except the wall time recorded in meta.
    assert a.plan.segments == b.plan.segments and a.iterations == b.iterations
    np.testing.assert_array_equal(a.plan.waypoints, b.plan.waypoints)
    assert c.plan.segments != a.plan.segments


@pytest.mark.parametrize("preset", ["m3", "m4", "m10", "m11"])
def test_edges_are_valid_actions_and_the_plan_replays_to_the_goal(
    kernels: CompiledKernels, preset: str
) -> None:
    opts = rrt_preset(preset)
    res = plan_rrt(PAPER, START, GOAL, opts, seed=1, kernels=kernels, keep_tree=True)
    assert res.found and res.plan is not None and res.tree is not None
    tree = res.tree
    n = tree.size
    lo, hi = opts.p_bounds
    assert np.all((tree.p[1:n] >= lo) & (tree.p[1:n] <= hi))
    assert np.all(tree.alpha[1:n] >= 0) and np.all(tree.duration[1:n] > 0)
    assert np.all(PAPER.domain.contains(tree.positions))
    # Every edge, replayed by the numpy reference propagation, ends at its child.
    par = tree.parent[1:n]
    ends, integral = propagate(PAPER, tree.pos[par], tree.theta[1:n], tree.p[1:n, None],
                               tree.length[1:n])
    assert np.max(np.abs(ends - tree.pos[1:n])) < 1e-8
    np.testing.assert_allclose(integral[:, 0] / tree.duration[1:n], tree.alpha[1:n],
                               rtol=1e-10)
    if opts.constraint.value != "none":
        da, dm = unit_speed_divergence(PAPER, tree.pos[par], tree.theta[1:n], tree.p[1:n])
        assert np.all((dm if opts.constraint.value == "dm" else da) < 0)
    # The plan, replayed in time by the simulator, ends where the tree says.
    sim = simulate(res.plan, PAPER)
    assert res.plan.waypoints is not None
    assert np.max(np.abs(sim.boundaries - res.plan.waypoints)) < 1e-6
    assert sim.goal_reached


def test_cr_rrt_dm_edges_meet_the_strict_constraint(kernels: CompiledKernels) -> None:
    # The paper's node-only check (the pair is across curvature cells: the path-wise m6
    # refuses it with a certificate, tests/test_contraction.py).
    opts = replace(rrt_preset("m6w"), max_iter=3000)
    res = plan_rrt(PAPER, (0.2, 0.3), (0.6, 0.7), opts, seed=0, kernels=kernels,
                   keep_tree=True)
    tree = res.tree
    assert tree is not None and tree.size > 50
    n = tree.size
    _, dm = unit_speed_divergence(PAPER, tree.pos[tree.parent[1:n]], tree.theta[1:n],
                                  tree.p[1:n])
    assert np.all(dm < 0)


def test_rrt_star_best_cost_never_increases(kernels: CompiledKernels) -> None:
    res = plan_rrt(PAPER, START, GOAL, replace(rrt_preset("m4"), extra_iterations=1500),
                   seed=2, kernels=kernels)
    assert res.found
    costs = np.array([c for _, c in res.cost_history])
    assert costs.size > 1000
    assert np.all(np.diff(costs) <= 0)
    assert costs[-1] < costs[0]  # rewiring did find cheaper paths
    assert res.best_cost == costs[-1]


def test_unreachable_within_budget_reports_not_found_with_evidence(
    kernels: CompiledKernels,
) -> None:
    res = plan_rrt(PAPER, START, (1.8, 2.4), replace(rrt_preset("m3"), max_iter=200),
                   seed=0, kernels=kernels)
    assert not res.found and res.plan is None
    assert res.iterations == 200 and res.tree_size > 1 and "budget" in res.reason
    assert res.summary()["found"] is False and res.first_found_iteration is None


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [({"action_size": 0.0}, "action_size"), ({"action_size": -1.0}, "action_size"),
     ({"rewire_radius": -0.1}, "rewire_radius"), ({"p_min": 2.0, "p_max": 0.0}, "p_min"),
     ({"candidates": 0}, "candidates"), ({"constraint": "dq"}, "constraint"),
     ({"bias": float("nan")}, "bias")],
)
def test_bad_parameters_are_refused(kwargs, needle: str) -> None:
    with pytest.raises(InvalidParameterError, match=needle):
        RrtOptions(**kwargs)


def test_bad_endpoints_and_seed_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="`start`"):
        plan_rrt(PAPER, (5.0, 0.0), GOAL)
    with pytest.raises(InvalidParameterError, match="`seed`"):
        plan_rrt(PAPER, START, GOAL, seed=1.5)  # type: ignore[arg-type]


def _action_error(hill: PaperHill, q: np.ndarray, theta: np.ndarray,
                  length: float) -> np.ndarray:
    """The larger of: the sum over two RK4 steps of dq/ds = R(theta) g/|g| of
    (h/6)^2 |k4 - f(next)|^2 (the embedded pair), and the step doubling's |two steps - one
    step|^2 / 15^2."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]

    def f(z: np.ndarray) -> np.ndarray:
        g = hill.gradient(z)
        g = g / np.linalg.norm(g, axis=-1, keepdims=True)
        return np.concatenate([c * g[:, :1] - s * g[:, 1:], s * g[:, :1] + c * g[:, 1:]], 1)

    def step(z: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        nxt = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return nxt, (h / 6) ** 2 * np.sum((k4 - f(nxt)) ** 2, axis=-1)

    q = np.array(q, dtype=float)
    mid, e1 = step(q, length / 2)
    end, e2 = step(mid, length / 2)
    whole, _ = step(q, length)
    return np.maximum(e1 + e2, np.sum((end - whole) ** 2, axis=-1) / 225.0)


def test_compiled_kernels_match_numpy_references(kernels: CompiledKernels) -> None:
    rng = np.random.default_rng(3)
    q = np.array([0.3, 1.2])
    th, p = rng.uniform(-np.pi, np.pi, 16), rng.uniform(0, 2, 16)
    ends, integral, da, dm, score = kernels.candidates(q, th, p, 0.025, np.array([1.0, 1.0]),
                                                       1.5, (-2, 2, 0, 2.5),
                                                       KERNEL_CODES[Constraint.DM])
    ref_end, ref_int = propagate(PAPER, np.broadcast_to(q, (16, 2)), th, p[:, None],
                                 np.full(16, 0.025))
    ref_da, ref_dm = unit_speed_divergence(PAPER, q, th, p)
    np.testing.assert_allclose(ends, ref_end, atol=1e-14)
    np.testing.assert_allclose(integral, ref_int[:, 0], rtol=1e-12)
    np.testing.assert_allclose(da, ref_da, atol=1e-12)
    np.testing.assert_allclose(dm, ref_dm, atol=1e-12)
    expect = np.linalg.norm(ends - 1.0, axis=1) * np.exp(1.5 * da)
    expect[ref_dm >= 0] = np.inf
    np.testing.assert_allclose(score, expect, rtol=1e-12)
    # Path-wise D_m: the largest of D_m at the start, the RK4 midpoint and the end.
    qs = np.broadcast_to(q, (16, 2))
    mid, _ = propagate(PAPER, qs, th, p[:, None], np.full(16, 0.0125), substeps=1)
    ref_path = np.max([ref_dm, unit_speed_divergence(PAPER, mid, th, p)[1],
                       unit_speed_divergence(PAPER, ref_end, th, p)[1]], axis=0)
    *_, score_path = kernels.candidates(q, th, p, 0.025, np.array([1.0, 1.0]), 1.5,
                                        (-2, 2, 0, 2.5), PATH_DM_CODE)
    expect_path = np.linalg.norm(ends - 1.0, axis=1) * np.exp(1.5 * da)
    expect_path[ref_path >= 0] = np.inf
    np.testing.assert_allclose(score_path, expect_path, rtol=1e-12)
    br_da, br_dm, br_path, br_int, br_slope, br_steep, _ = kernels.branches(
        qs[:5].copy(), th[:5], np.full(5, 0.025), np.array([p[0], p[0], p[0]]))
    # the smallest |grad h|^2 on the way (midpoint and end), and the floor that uses it
    ref_slope = np.minimum(np.sum(PAPER.gradient(mid) ** 2, -1),
                           np.sum(PAPER.gradient(ref_end) ** 2, -1))
    np.testing.assert_allclose(br_slope[:, 0], ref_slope[:5], rtol=1e-12)
    floor = float(np.sqrt(np.median(ref_slope)))
    *_, score_floor = kernels.candidates(q, th, p, 0.025, np.array([1.0, 1.0]), 1.5,
                                         (-2, 2, 0, 2.5), 0.0, floor)
    np.testing.assert_array_equal(np.isinf(score_floor), ref_slope < floor**2)
    ref_steep = np.maximum(np.sum(PAPER.gradient(mid) ** 2, -1),
                           np.sum(PAPER.gradient(ref_end) ** 2, -1))
    np.testing.assert_allclose(br_steep[:, 0], ref_steep[:5], rtol=1e-12)
    ceiling = float(np.sqrt(np.median(ref_steep)))
    *_, score_ceiling = kernels.candidates(q, th, p, 0.025, np.array([1.0, 1.0]), 1.5,
                                           (-2, 2, 0, 2.5), 0.0, 0.0, ceiling)
    np.testing.assert_array_equal(np.isinf(score_ceiling), ref_steep > ceiling**2)
    ref_p0 = np.max([unit_speed_divergence(PAPER, z[:5], th[:5], p[0])[1]
                     for z in (qs, mid, ref_end)], axis=0)
    np.testing.assert_allclose(br_path[:, 0], ref_p0, atol=1e-12)
    np.testing.assert_allclose(br_da[:, 0], unit_speed_divergence(PAPER, qs[:5], th[:5], p[0])[0],
                               atol=1e-12)
    assert np.all(br_dm <= br_path) and br_int.shape == (5, 3)
    # the action's error estimate, from the arc-length field by hand (on actions long enough
    # for it to stand above round-off)
    ref_err = _action_error(PAPER, qs, th, 0.4)
    *_, long_err = kernels.branches(qs.copy(), th, np.full(16, 0.4), np.full(3, p[0]))
    np.testing.assert_allclose(long_err[:, 0], ref_err, rtol=1e-7)  # 2 of 16: the doubling's
    tol = float(np.sqrt(np.median(ref_err))) / 0.4
    *_, score_err = kernels.candidates(q, th, p, 0.4, np.array([1.0, 1.0]), 1.5,
                                       (-2, 2, 0, 2.5), 0.0, 0.0, np.inf, tol)
    assert 0 < np.isinf(score_err).sum() < th.size
    np.testing.assert_array_equal(np.isinf(score_err), ref_err > (tol * 0.4) ** 2)
    nodes = q + rng.normal(scale=0.01, size=(11, 2))
    target = q + np.array([0.012, -0.004])
    th_c, ln_c, res_c = kernels.steer(nodes, target)
    ref = steer(PAPER, nodes, target)
    assert ref.ok.all() and np.all(res_c < 1e-10)
    np.testing.assert_allclose(ln_c, ref.length, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (th_c - ref.theta))), 0.0, atol=1e-9)
    end, _ = propagate(PAPER, nodes, th_c, np.ones((11, 1)), ln_c)
    assert np.max(np.abs(end - target)) < 1e-9


def test_every_cli_method_name_has_options() -> None:
    assert set(RRT_PLANNERS) == {"kd-rrt", "b-rrt", "cr-rrt", "b-rrt-star", "cr-rrt-star"}
    assert RRT_PLANNERS["kd-rrt"].bias == 0.0 and RRT_PLANNERS["b-rrt"].bias == 1.5


def test_kernels_are_built_once_per_process_outside_the_timed_region() -> None:
    from convnav.planners.compiled import kernels_for

    first, _ = kernels_for(PAPER, 16)
    again, seconds = kernels_for(PAPER, 16)
    assert again is first and seconds < 0.05
    res = plan_rrt(PAPER, (-1.5, 0.3), (-1.2, 0.6), rrt_preset("m3"), seed=1)
    assert res.build_time_s < 0.05  # already built: nothing is compiled inside the search


def test_tree_index_matches_brute_force_as_it_grows() -> None:
    from convnav.planners.tree import Tree

    rng = np.random.default_rng(11)
    tree = Tree(np.zeros(2))
    kinds = set()
    for n in (100, 600, 5000, 9000, 14000, 30000):
        while tree.size < n:
            tree.add(rng.uniform(-2, 2, 2), int(rng.integers(tree.size)), 0.0, 1.0, 0.0, 1.0,
                     0.0, 0.0)
            if tree.size % 500 == 0:
                tree.nearest(np.zeros(2))  # queries as the search makes them re-index
        pts = tree.positions
        for q in rng.uniform(-2.2, 2.2, (40, 2)):
            d = np.linalg.norm(pts - q, axis=1)
            assert tree.nearest(q) == int(np.argmin(d))
            assert sorted(tree.within(q, 0.1).tolist()) == np.flatnonzero(d <= 0.1).tolist()
        kinds.add(len(tree._blocks))
        assert len(tree._blocks) <= 2  # a query visits two k-d trees at most, at any size
    assert kinds == {0, 1, 2}  # brute force alone, the large tree, and large + middle


def test_a_tree_copied_without_a_subtree_keeps_every_other_path() -> None:
    """``Tree.copy(drop)``: the nodes off the dropped subtree keep their order, position,
    action and cost, and each one's path from the root is the same sequence of positions;
    a reparented node (its parent added after it) is remapped too; the root cannot go."""
    from convnav.planners.tree import Tree

    rng = np.random.default_rng(5)
    tree = Tree(np.zeros(2))
    for _ in range(3000):
        tree.add(rng.uniform(-2, 2, 2), int(rng.integers(tree.size)), float(rng.uniform()),
                 1.0, 0.0, 1.0, 0.1, float(rng.uniform()))
    late = tree.add(np.array([9.0, 9.0]), 0, 0.0, 1.0, 0.0, 1.0, 0.1, 0.5)
    tree.reparent(7, late, 0.3, 1.0, 0.0, 1.0, 0.1, 0.7)  # node 7 now below a later node
    drop = int(tree.children[0][1])
    gone = set(tree.path_to(drop).tolist()[-1:])
    stack = [drop]
    while stack:
        j = stack.pop()
        gone.add(j)
        stack.extend(tree.children[j])
    out = tree.copy(drop=drop)
    kept = [j for j in range(tree.size) if j not in gone]
    assert out.size == len(kept) and 7 in kept
    np.testing.assert_array_equal(out.positions, tree.positions[kept])
    np.testing.assert_array_equal(out.cost[: out.size], tree.cost[kept])
    np.testing.assert_array_equal(out.theta[: out.size], tree.theta[kept])
    for new, old in enumerate(kept):
        np.testing.assert_array_equal(out.pos[out.path_to(new)], tree.pos[tree.path_to(old)])
    assert sum(len(c) for c in out.children) == out.size - 1  # every node but the root
    whole = tree.copy()
    assert whole.size == tree.size and whole.nearest(np.array([9.0, 9.0])) == late
    with pytest.raises(ValueError, match="root"):
        tree.copy(drop=0)


def test_choose_parent_lets_the_nearest_node_compete_only_in_the_biased_extension(
        kernels: CompiledKernels) -> None:
    from convnav.planners.rrt import STAR_POWERS, StarExtension
    from convnav.planners.search import Edge, _best_parent
    from convnav.planners.tree import Tree

    tree = Tree(np.asarray(START, dtype=float))
    # the extension's own edge from the root (theta 0.3, p 1.3, a = 0.005), made expensive
    ends, integral = propagate(PAPER, np.array([START], dtype=float), np.array([0.3]),
                               np.array([[1.3]]), np.array([0.005]))
    new = ends[0]
    dear = Edge(0.3, 1.3, float(integral[0, 0]), 0.005, 1e9)
    powers = np.asarray(STAR_POWERS)
    for extension, competes in ((StarExtension.BIASED, True), (StarExtension.NEAREST, False)):
        o = replace(rrt_preset("m4"), star_extension=extension)
        parent, edge = _best_parent(kernels, tree, o, 0, new, dear, powers,
                                    tree.within(new, o.rewire_radius), (0.0, np.inf, np.inf))
        assert parent == 0
        if competes:  # the root's exact branch to `new` replaces the dear edge
            assert edge.cost < dear.cost and edge.p in STAR_POWERS
            # the branch is the exact arc (theta, length) from the root to `new`
            end, _ = propagate(PAPER, np.array([START], dtype=float), np.array([edge.theta]),
                               np.array([[edge.p]]), np.array([edge.length]))
            np.testing.assert_allclose(end[0], new, atol=1e-8)
        else:
            assert edge == dear


def test_bias_makes_the_search_more_convergent(kernels: CompiledKernels) -> None:
    """B-RRT (b = 1.5) against KD-RRT (b = 0) on the same seeds: measured mean log E_a -2.78
    against -0.17. (On such pairs the biased RRT* needs 10-35k iterations: its test, next,
    uses shorter pairs.)"""
    pairs = [((-1.5, 0.3), (-1.0, 0.9)), ((0.5, 0.4), (1.0, 1.0)), ((-0.5, 1.5), (0.1, 2.1))]

    def mean_log_ea(options: RrtOptions) -> float:
        out = []
        for i, (s, g) in enumerate(pairs):
            res = plan_rrt(PAPER, s, g, options, seed=i, kernels=kernels)
            assert res.found and res.plan is not None
            out.append(simulate(res.plan, PAPER).log_E_a)
        return float(np.mean(out))

    assert mean_log_ea(rrt_preset("m3")) < mean_log_ea(RRT_PLANNERS["kd-rrt"]) - 1.0


def test_the_biased_extension_makes_rrt_star_more_convergent(kernels: CompiledKernels) -> None:
    """B-RRT* extending with B-RRT's biased selection against the preset's nearest-end
    extension, same seeds. The two pairs are short enough for the suite (1-3k iterations);
    of 10 short random pairs (scratch search) they are the two where the extension changed
    the path, measured log E_a -1.03 / -1.49 biased against -0.71 / -0.34 (on the other
    eight the two extensions end within 0.12). benchmarks/rrt.py measures the long pairs."""
    pairs = [((-0.69, 1.89), (-1.16, 1.77)), ((1.36, 2.13), (1.04, 1.62))]
    nearest = replace(rrt_preset("m4"), max_iter=8000, time_limit=1e9)
    biased = replace(nearest, star_extension=StarExtension.BIASED)

    def mean_log_ea(options: RrtOptions) -> float:
        out = []
        for s, g in pairs:
            res = plan_rrt(PAPER, s, g, options, seed=0, kernels=kernels)
            assert res.found and res.plan is not None
            out.append(simulate(res.plan, PAPER).log_E_a)
        return float(np.mean(out))

    assert mean_log_ea(biased) < mean_log_ea(nearest) - 0.5


def test_the_bias_scale_is_one_on_the_paper_hill_and_follows_the_terrain_s_curvature() -> None:
    """B-RRT's bias on other terrain (``convnav.planners.bias``): exactly 1 on the paper
    hill; its curvature rate against finite differences of the heights; and the scaling
    law of a magnified map (h'(q') = h(s q') / s: H' = s H, the slopes unchanged)."""
    paper = PaperHill()
    assert bias_scale(paper) == 1.0
    d = paper.domain
    q = np.stack(np.meshgrid(np.linspace(d.x_min, d.x_max, LATTICE),
                             np.linspace(d.y_min, d.y_max, LATTICE)), -1).reshape(-1, 2)
    e = 1e-4
    dx, dy = np.array([e, 0.0]), np.array([0.0, e])
    h = paper.height
    g = np.stack([h(q + dx) - h(q - dx), h(q + dy) - h(q - dy)], -1) / (2 * e)
    hxx = (h(q + dx) - 2 * h(q) + h(q - dx)) / e**2
    hyy = (h(q + dy) - 2 * h(q) + h(q - dy)) / e**2
    hxy = (h(q + dx + dy) - h(q + dx - dy) - h(q - dx + dy) + h(q - dx - dy)) / (4 * e**2)
    norm = np.linalg.norm(np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2),
                          ord=2, axis=(-2, -1))
    slope = np.linalg.norm(g, axis=-1)
    assert curvature_rate(paper) == pytest.approx(float(np.median(norm / slope)), rel=1e-5)
    for factor in (1 / 3, 4.0):
        scaled = ScaledHill(paper, factor)
        assert curvature_rate(scaled) == pytest.approx(factor * curvature_rate(paper),
                                                       rel=1e-9)
        assert bias_scale(scaled) == pytest.approx(1 / factor, rel=1e-9)
