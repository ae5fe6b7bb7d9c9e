"""The README's performance table: every target of :data:`benchmarks.driver.TARGETS` with what it
is measured against, rendered from a ``bench.json``.

``make bench`` rewrites the table between :data:`START` and :data:`END` in ``README.md`` after a
full bench written to the default ``bench.json``, and a test checks that the README's table is
the one the committed ``bench.json`` gives, so the two cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from benchmarks.common import REPO_ROOT

README = REPO_ROOT / "README.md"
#: The docs page that carries the same table, above its profiles of the missed targets.
PERFORMANCE_PAGE = REPO_ROOT / "docs" / "performance.md"
#: Each file the table is written into, and where its link to the profiles points from there.
TABLE_FILES = ((README, "docs/performance.md"), (PERFORMANCE_PAGE, ""))
START = "<!-- bench table: written by `make bench` from bench.json -->"
END = "<!-- end of bench table -->"
#: The heading of docs/performance.md that profiles every goal not met; the table links to it.
MISSED_SECTION = "Goals not met: where the time goes"


def _anchor(heading: str) -> str:
    """The anchor a Markdown renderer (GitHub, mkdocs) gives a heading."""
    return "-".join("".join(ch for ch in heading.lower() if ch.isalnum() or ch in " -").split())


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms"


def _speedup(r: dict) -> tuple[str, str]:
    b = r["baseline"]
    return (f"{r['speedup_vs_baseline']:.0f}x",
            f"scipy `solve_ivp` RK45 over the lambdified sympy model at rtol {b['rtol']:g}, the "
            f"loosest that agrees within 0.5 %: {r['baseline_run_s']:.2f} s a run against ours "
            f"{_ms(r['run_s'])} ({r['speedup_same_tolerance']:.0f}x with ours at the same tolerances)")


def _studies(r: dict) -> tuple[str, str]:
    return (f"{r['studies_warm_s']:.1f} s",
            f"absolute: `ballplate study studies/chapter4.yaml studies/appendix_a.yaml`, "
            f"{r['reference_studies_runs']} runs with the edge refinement, figures and reports")


def _studies_ref(r: dict) -> tuple[str, str]:
    return (f"{r['studies_warm_vs_reference']:.2f}x",
            f"a hand-written fixed-step RK4 loop over the same {r['reference_studies_runs']} runs "
            f"on two threads: {r['reference_studies_s']:.2f} s against {r['studies_warm_s']:.1f} s")


def _floor(r: dict) -> tuple[str, str]:
    return (f"{r['overhead_vs_floor']:.2f}x",
            f"a bare RK4 loop (feed-forward law inline, no recording) making as many right-hand-side "
            f"evaluations ({r['floor_rhs_evaluations']:,}; ours {r['run_rhs_evaluations']:,}): "
            f"{_ms(r['floor_run_s'])} against {_ms(r['run_s'])}")


def _run_ref(r: dict) -> tuple[str, str]:
    return (f"{r['run_vs_reference']:.2f}x",
            f"a hand-written RK4 loop at equal accuracy, {r['reference_run_steps']:,} steps (ours "
            f"{r['run_accepted_steps']:,} dopri5 steps): {_ms(r['reference_run_s'])} against "
            f"{_ms(r['run_s_paired'])}, timed in turn")


def _scaling(ratio: str, serial: str, parallel: str,
             what: Callable[[dict], str]) -> Callable[[dict], tuple[str, str]]:
    """A two-workers-against-serial row: the ratio ``ratio``, the rates ``serial`` and
    ``parallel`` [runs/s] of the sweep ``what(res)`` names."""
    def row(r: dict) -> tuple[str, str]:
        return (f"{r[ratio]:.2f}x",
                f"the same {what(r)} serially: {r[serial]:.0f} runs/s (two workers: {r[parallel]:.0f})")
    return row


def _short_ref(r: dict) -> tuple[str, str]:
    return (f"{r['sweep_vs_reference']:.2f}x",
            f"the hand-written loop over the same runs on two threads: "
            f"{r['reference_sweep_runs_per_s']:.0f} runs/s (ours on two workers: "
            f"{r['sweep_short_runs_per_s_jobs2']:.0f})")


def _absolute(key: str, unit: str, spec: str, what: str) -> Callable[[dict], tuple[str, str]]:
    def row(r: dict) -> tuple[str, str]:
        return f"{format(r[key], spec)} {unit}", what
    return row


def _mpc(key: str, median: str, what: str) -> Callable[[dict], tuple[str, str]]:
    def row(r: dict) -> tuple[str, str]:
        return f"{r[key]:.0f} us", f"absolute; {what}, median {r[median]:.0f} us"
    return row


#: Per target: (measured, what it is measured against) from a bench.json.
ROWS: dict[str, Callable[[dict], tuple[str, str]]] = {
    "speedup_vs_baseline": _speedup,
    "studies_warm_s": _studies,
    "studies_warm_vs_reference": _studies_ref,
    "overhead_vs_floor": _floor,
    "run_vs_reference": _run_ref,
    "scaling_2_workers": _scaling("scaling_2_workers", "sweep_runs_per_s_jobs1", "sweep_runs_per_s_jobs2",
                                  lambda r: f"{r['sweep_runs']}-run sweep"),
    "scaling_2_workers_blas1": _scaling(
        "scaling_2_workers_blas1", "sweep_runs_per_s_jobs1_blas1", "sweep_runs_per_s_jobs2_blas1",
        lambda r: f"{r['sweep_runs']}-run sweep with BLAS on one thread on both sides,"),
    "scaling_2_workers_short": _scaling(
        "scaling_2_workers_short", "sweep_short_runs_per_s_jobs1", "sweep_short_runs_per_s_jobs2",
        lambda r: f"{r['sweep_short_runs']:,} one-period runs"),
    "sweep_vs_reference": _short_ref,
    "compile_fresh_s": _absolute("compile_fresh_s", "s", ".1f",
                                 "absolute: fresh processes, empty caches (the loop and the "
                                 "components of the thesis's studies)"),
    "compile_new_combination_s": _absolute("compile_new_combination_s", "s", ".2f",
                                           "absolute: components compiled before, never used together"),
    "compile_new_component_s": _absolute("compile_new_component_s", "s", ".2f",
                                         "absolute: the DC motor actuator, the rest compiled"),
    "startup_simulate_s": _absolute("startup_simulate_s", "s", ".2f",
                                    "absolute: `ballplate simulate` of the Fig 3.28 config, "
                                    "warm, the whole command"),
    "startup_simulate_figures_s": _absolute("startup_simulate_figures_s", "s", ".2f",
                                            "absolute: the same, writing its two figures"),
    "mpc_sample_max_us": _mpc("mpc_sample_max_us", "mpc_sample_median_us",
                              "2,000 warm-started samples on perturbed states"),
    "mpc_replan_sample_max_us": _mpc("mpc_replan_sample_max_us", "mpc_replan_sample_median_us",
                                     "the same samples with the re-planned recovery"),
}


def readme_table(res: dict, page: str = "docs/performance.md") -> str:
    """The README's performance section body (between the markers) for the bench ``res``;
    ``page``: the performance page as the file holding the table links to it ("" from the
    page itself)."""
    # imported here: the driver imports this module
    from benchmarks.driver import TARGETS, busy_probes, probe_checks

    m = res["machine"]
    load = f"{m['loadavg_start'][0]:.2f} at the start, {m['loadavg_end'][0]:.2f} at the end"
    probes = [f"{what} at {check['ratio']:.2f}x" for what, check in probe_checks(res)]
    if probes:
        state = "busy" if busy_probes(res) else "quiet"
        their = "their medians" if len(probes) > 1 else "its median"
        load += f"; {' and '.join(probes)} {their} over the recent benches: a {state} machine"
    lines = [
        f"`make bench` of {res['created'][:16].replace('T', ' ')} UTC, commit {res['git_commit']}, "
        f"{m['cpu_count']} cores{' (' + m['cpu_model'] + ')' if m.get('cpu_model') else ''}, "
        f"load average {load}. Medians; each ratio is against a "
        "reference measured in the same bench. Where the time goes for each goal not met: "
        f"[{MISSED_SECTION.split(':')[0].lower()}]({page}#{_anchor(MISSED_SECTION)}).",
        "",
        "| measure | goal | measured | measured against | |",
        "|---|---|---|---|---|",
    ]
    for key, (op, threshold, what) in TARGETS.items():
        try:
            value, against = ROWS[key](res)
        except (KeyError, TypeError, ValueError):  # not measured by this bench (--quick)
            value, against = "n/a", "not measured in this bench"
        verdict = res["targets"][key]["verdict"].lower()
        unit = " s" if key.endswith("_s") else " us" if key.endswith("_us") else "x"
        goal = f"{op.replace('>=', '≥').replace('<=', '≤')} {threshold:g}{unit}"
        lines.append(f"| {what} | {goal} | {value} | {against} | {verdict} |")
    return "\n".join(lines)


def readme_section(text: str) -> str | None:
    """The table between the markers of a README's text (None when the markers are missing)."""
    if START not in text or END not in text:
        return None
    return text.split(START, 1)[1].split(END, 1)[0].strip("\n")


def update_readme(res: dict, path: Path = README, page: str = "docs/performance.md") -> bool:
    """Write :func:`readme_table` (linking to ``page``) between the markers of ``path``;
    False when they are missing."""
    text = path.read_text()
    if readme_section(text) is None:
        return False
    head, rest = text.split(START, 1)
    tail = rest.split(END, 1)[1]
    path.write_text(f"{head}{START}\n{readme_table(res, page)}\n{END}{tail}")
    return True


def update_tables(res: dict) -> list[Path]:
    """Write the table into every file of :data:`TABLE_FILES`; the files written."""
    return [path for path, page in TABLE_FILES if update_readme(res, path, page)]
