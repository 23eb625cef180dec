"""Planning benchmark: how fast `full` plans, and how good our shooting order is.

Figures, all from one run (written to the "planning" section of docs/benchmarks.md):

- Time to plan `full` (6561 captures; target < 10 s; wall clock and the process's
  CPU time, since the machine is shared), against the same run's planning without
  the optimiser (pairs, IK, quantisation and timing in the naive
  order): the ratio is what ordering costs on top of the work every plan must do.
- Motion time of our order against the naive order (light-major lexicographic, as
  existing rigs shoot) and against OR-Tools' routing solver (guided local search,
  fixed time limit) on instances it can handle: azari22:azari22 (484) and btf-c (242).
  OR-Tools gets the very matrix our sequencer minimises (move times between the IK
  poses, in integer milliseconds); both tours are then unwound, quantised and timed
  the same way.
  `full` is not given to OR-Tools: a dense 6562² matrix (43 M arcs) through its
  Python interface does not fit this benchmark's budget on a shared 2-core machine;
  for `full` we report ours against the naive order and against our own
  nearest-neighbour construction.

Rerun: `.venv/bin/python -m pytest -q tests/bench/bench_plan.py -s` (or `make bench`).
"""

from __future__ import annotations

import time

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from btfrig.planning import joint_steps
from btfrig.planning.motion_time import MoveModel
from btfrig.planning.planner import build_plan, motion_times, plan_targets, sequence, start_pose_steps
from btfrig.rig import load_rig
from btfrig.planning.sequencing import MoveCosts, order_poses
from tests.bench.report import write_section

ORTOOLS_SECONDS = {"azari22:azari22": 30, "btf-c": 15}


def ortools_order(costs: MoveCosts, seconds: int) -> np.ndarray:
    n = costs.depot + 1
    a, b = np.repeat(np.arange(n), n), np.tile(np.arange(n), n)
    matrix = np.rint(costs.many(a, b).reshape(n, n) * 1000).astype(np.int64)
    np.fill_diagonal(matrix, 0)
    rows = matrix.tolist()
    manager = pywrapcp.RoutingIndexManager(n, 1, costs.depot)
    routing = pywrapcp.RoutingModel(manager)
    cb = routing.RegisterTransitCallback(lambda i, j: rows[manager.IndexToNode(i)][manager.IndexToNode(j)])
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.seconds = seconds
    solution = routing.SolveWithParameters(params)
    assert solution is not None, "OR-Tools found no tour"
    order, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if node != costs.depot:
            order.append(node)
        index = solution.Value(routing.NextVar(index))
    return np.array(order, np.int64)


def realised_motion(rig, poses_in_order: np.ndarray) -> float:
    return float(np.sum(motion_times(rig, poses_in_order)[2]))


def test_planning_benchmark():
    rig = load_rig()
    model = MoveModel.from_rig(rig)
    start_deg = joint_steps.steps_to_degrees(rig, start_pose_steps(rig)[None, :])[0]
    fixed = np.zeros(4, bool)  # the sequencer prices the turntable on its IK angle

    # --- time to plan `full`, against planning it without the optimiser
    c0 = time.process_time()
    tg = plan_targets(rig, "full", "shift")
    realised_motion(rig, tg.poses)
    c_baseline = time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    full = build_plan(rig, "full", "shift")
    t_full, c_full = time.perf_counter() - t0, time.process_time() - c0
    full_first = order_poses(model, tg.poses, start_deg, fixed)

    rows = []
    for spec, seconds in ORTOOLS_SECONDS.items():
        tg = plan_targets(rig, spec, "shift")
        t0 = time.perf_counter()
        order = sequence(rig, tg.poses)
        t_ours = time.perf_counter() - t0
        ours = realised_motion(rig, tg.poses[order])
        naive = realised_motion(rig, tg.poses)
        costs = MoveCosts(model, tg.poses, start_deg, fixed)
        our_tour = float(np.sum(costs.many(np.concatenate([[costs.depot], order[:-1]]), order)))
        t0 = time.perf_counter()
        ort = ortools_order(costs, seconds)
        t_ort = time.perf_counter() - t0
        ort_realised = realised_motion(rig, tg.poses[ort])
        ort_tour = float(np.sum(costs.many(np.concatenate([[costs.depot], ort[:-1]]), ort)))
        rows.append((spec, len(tg.poses), naive, ours, ort_realised, our_tour, ort_tour, t_ours, t_ort))

    md = [
        "How fast `btfrig plan` plans and how good its shooting order is (tests/bench/bench_plan.py).",
        "",
        f"- Planning `full` (6561 captures, shift): **{c_full:.2f} s CPU** ({t_full:.2f} s wall on the shared machine; "
        f"target < 10 s); the same pipeline without the optimiser (pairs, IK, quantisation, timing in naive order) took "
        f"{c_baseline:.2f} s CPU in this run: ratio **{c_full / c_baseline:.1f}×**.",
        f"- `full` motion time: ours {full.motion_time_s / 3600:.2f} h vs naive {full.naive_motion_time_s / 3600:.2f} h: "
        f"ratio **{full.motion_time_s / full.naive_motion_time_s:.3f}**; the local search took the nearest-neighbour "
        f"tour down by a factor {full_first.cost_s / full_first.construction_cost_s:.3f} "
        "(OR-Tools is not run on `full`, see the module docstring).",
        "",
        "| product | captures | ours / naive | ours / OR-Tools (realised) | TSP tour ours / OR-Tools | our time | OR-Tools time |",
        "|---|---|---|---|---|---|---|",
    ]
    for spec, n, naive, ours, ort_r, our_tour, ort_tour, t_ours, t_ort in rows:
        md.append(
            f"| {spec} | {n} | {ours / naive:.3f} ({ours / 60:.1f} vs {naive / 60:.1f} min) | {ours / ort_r:.3f} "
            f"| {our_tour / ort_tour:.3f} | {t_ours:.2f} s | {t_ort:.0f} s (GLS limit) |"
        )
    md += [
        "",
        "\"Realised\" is the motion time of the plan the rig would run: the turntable unwound inside its cable travel, "
        "integer microsteps, backlash overshoots and settle included, for both orders. \"TSP tour\" compares the two "
        "solvers on the identical cost matrix, before unwinding. Ratios below 1 mean ours is faster.",
    ]
    write_section("planning", "\n".join(md))
    print("\n".join(md))

    assert c_full < 10.0
    for spec, n, naive, ours, ort_r, our_tour, ort_tour, *_ in rows:
        assert ours < 0.7 * naive, spec
        assert ours <= 1.03 * ort_r, spec  # "within a few percent" of the strong general solver
        assert our_tour <= 1.03 * ort_tour, spec
