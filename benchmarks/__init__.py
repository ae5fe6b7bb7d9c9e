"""Performance benchmarks of the simulator (``make bench`` = ``python -m benchmarks``).

Outside the package on purpose: nothing in ``ballplate_cli`` imports it. Eight measurements and
a floor, each reported as the median of several repetitions (the machine this runs on is shared
and noisy; the minimum is recorded too):

1. ``rhs_us`` (:mod:`benchmarks.rhs`): microseconds per right-hand-side call of each plant model
   (coupled, decoupled, linear), timed inside a compiled numba loop; the cost of one call from
   Python (numba dispatch) is reported separately.
2. ``run_s`` (:mod:`benchmarks.run`): wall time of one closed-loop run (feed-forward controller,
   coupled plant, quadrifolium, T_r = 6 s, four periods, default integrator settings) after
   warm-up, with a breakdown (simulate, metrics) and the same run with fixed-step RK4 at 1 ms.
   ``floor_run_s``: a bare fixed-step RK4 loop over the generated coupled RHS with the
   feed-forward law inline and as many RHS evaluations as the default run;
   ``overhead_vs_floor`` = ``run_s`` / ``floor_run_s`` (target <= 1.3).
3. ``baseline_run_s`` (:mod:`benchmarks.baseline`): the same run with ``solve_ivp`` over a
   sympy-lambdified model, at the loosest tolerance that agrees with our LSED within 0.5 %.
4. ``sweep_runs_per_s_jobs1`` / ``_jobs2`` (:mod:`benchmarks.sweep`): sweep throughput, serial
   and with two loky workers.
5. ``studies_warm_s`` / ``studies_cold_s`` (:mod:`benchmarks.studies`): ``ballplate study`` of
   Chapter 4 + Appendix A end to end (one command, as ``make reproduce`` runs them), numba
   cache warm and cold.
6. ``compile_*`` (:mod:`benchmarks.compile`): compile costs from empty caches, of a new
   combination of compiled components and of one new component.
7. ``startup_simulate_s`` (:mod:`benchmarks.startup`): a warm ``ballplate simulate``, whole
   command, without and with its figures.
8. ``mpc_sample_max_us`` (:mod:`benchmarks.mpc_realtime`): the worst-case compute time of one
   orbit-MPC controller sample (target <= 1 ms, so the lab's computer can run it at 500 Hz).

The hand-written reference loop (:mod:`benchmarks.reference`: fixed-step RK4 over the generated
coupled RHS with the studies' controllers inline, computing the normalized LSED itself) runs the
same work as items 2, 4 and 5: ``run_vs_reference`` (one run against the loop at equal
accuracy, target <= 1.5), ``sweep_vs_reference`` (a sweep of 1,000 short runs, the loop's rate
over ours on two workers, target <= 1.3; with ``scaling_2_workers_short`` >= 1.8) and
``studies_warm_vs_reference`` (the studies warm against the loop over the same runs on two
threads, target <= 2), each with a per-run check that the loop's LSED agrees with ours.

Results are printed with the targets (PASS/MISS) and written to ``bench.json`` at the repository
root, keeping the previous file's headline numbers in its ``history`` list
(:mod:`benchmarks.driver`). ``--quick`` shortens everything and skips items 5 to 7.
"""

from benchmarks.baseline import LSED_AGREEMENT, SympyBaseline, build_baseline
from benchmarks.common import DEFAULT_OUT, PACKAGE_DIR, REPO_ROOT
from benchmarks.driver import (
    busy_probes,
    floor_vs_recent,
    format_table,
    history_entry,
    main,
    merged_history,
    rhs_vs_recent,
    run_benchmarks,
)
from benchmarks.rhs import random_states
from benchmarks.run import floor_arguments, floor_loop, floor_trajectory
from benchmarks.studies import numba_cache_files

__all__ = ["LSED_AGREEMENT", "SympyBaseline", "build_baseline", "DEFAULT_OUT", "PACKAGE_DIR",
           "REPO_ROOT", "busy_probes", "floor_vs_recent", "format_table", "history_entry", "main",
           "merged_history", "rhs_vs_recent", "run_benchmarks", "random_states", "floor_arguments",
           "floor_loop", "floor_trajectory", "numba_cache_files"]
