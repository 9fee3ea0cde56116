"""The performance targets (docs/performance.md), each judged from one suite run.

Every row compares two numbers measured in the same run. Times on a shared machine are
judged in CPU time where the target is a ratio of computations (the C reference, the
compiled run, the compiler): CPU time does not count waiting for a core, wall time does.
Wall time is judged where the target is about waiting (start-up, the sweep on 2 cores).
Both are reported for every row.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from operator import truediv
from typing import Any

from symtdc._outputs import record
from symtdc.benchmark.reference import CONTROLLERS


@dataclass(frozen=True)
class Target:
    """One row: what is promised, what was measured, and whether it holds."""

    name: str
    target: str
    measured: str
    ratio: float
    limit: float
    met: bool
    judged_on: str

    #: Plain-JSON view
    as_dict = record


def _row(name: str, target: str, measured: str, ratio: float, limit: float, on: str) -> Target:
    return Target(name, target, measured, ratio, limit, bool(ratio <= limit), on)


def targets(data: dict[str, Any]) -> list[Target]:
    """The rows that ``data`` (a suite run, :func:`symtdc.benchmark.suite.run_suite`) can
    judge; a quick run lacks some."""
    rows = []
    for ctrl in CONTROLLERS:
        r = data.get(f"paper_{ctrl}")
        if r is None:
            continue
        rows.append(
            _row(
                f"simulate() again, {ctrl}",
                "<= 1.5x the hand-written C per 10 s run",
                f"CPU {r['simulate_cpu_s'] * 1e3:.2f} ms vs C {r['c_cpu_s'] * 1e3:.2f} ms "
                f"(medians); wall {r['simulate_s'] * 1e3:.2f} ms vs {r['c_s'] * 1e3:.2f} ms "
                f"(paired {r['simulate_to_c_paired']:.2f}x)",
                r["simulate_to_c_cpu_paired"],
                1.5,
                "CPU time, median of paired ratios",
            )
        )
    s = data.get("startup")
    if s is not None:
        rows.append(
            _row(
                "symtdc simulate --compiled --time 10, start to exit (warm)",
                "<= 0.3 s",
                f"wall {s['simulate_s']:.3f} s, CPU {s['simulate_cpu_s']:.3f} s",
                s["simulate_s"] / 0.3,
                1.0,
                "wall time",
            )
        )
        rows.append(
            _row(
                "the same, against python -c 'import casadi, numpy'",
                "<= 3x",
                f"wall {s['simulate_s']:.3f} s vs {s['import_s']:.3f} s; CPU "
                f"{s['simulate_cpu_s']:.3f} s vs {s['import_cpu_s']:.3f} s "
                f"({s['simulate_cpu_s'] / s['import_cpu_s']:.2f}x)",
                s["simulate_s"] / s["import_s"],
                3.0,
                "wall time",
            )
        )
    mj = data.get("mujoco_loop")
    if mj is not None:
        rows.append(
            _row(
                "10 s MuJoCo Panda loop, compiled controller (--plant mujoco)",
                "<= 2x mj_step alone for the same number of steps",
                f"CPU {mj['loop_cpu_s']:.3f} s vs {mj['mj_step_cpu_s']:.3f} s for "
                f"{mj['mj_steps']} steps (medians; controller {mj['controller_backend']})",
                mj["loop_to_mj_step_cpu_paired"],
                2.0,
                f"CPU time, median of {mj['repeats']} paired ratios",
            )
        )
    b = data.get("batch")
    if b is not None:
        runs, cpu, alone = b["runs"], b["thread_cpu_per_run_s"], b["c_cpu_per_run_s"]
        busy = b.get("c_two_processes_cpu_per_run_s")  # absent in runs before 2026-12-15
        paired = "thread_cpu_to_c_busy_paired" in b
        if busy is None:
            measured, ratio, on = f"{cpu * 1e3:.2f} ms vs C {alone * 1e3:.2f} ms", cpu / alone, ""
        else:
            to_alone = b["thread_cpu_to_c_alone_paired"] if paired else cpu / alone
            measured = (
                f"{cpu * 1e3:.2f} ms vs C {busy * 1e3:.2f} ms with both cores busy (two C "
                f"processes at once); one C process alone {alone * 1e3:.2f} ms: "
                f"{to_alone:.2f}x"
            )
            ratio = b["thread_cpu_to_c_busy_paired"] if paired else cpu / busy
            on = ", against the C on as many cores"
        if paired:
            measured += f" (medians of {b['rounds']} rounds)"
            on += f", median of {b['rounds']} paired ratios"
        rows.append(
            _row(
                f"{runs}-run Monte Carlo sweep, compiled, warm: CPU per run",
                "<= 1.3x the C",
                measured,
                ratio,
                1.3,
                "CPU time" + on,
            )
        )
        c2 = b["c_two_processes_wall_s"]
        limit = 1.3 * c2 + 0.5
        rows.append(
            _row(
                f"{runs}-run sweep: wall on {b['workers']} cores (thread pool)",
                "<= 1.3x two C processes of runs/2 each, + 0.5 s",
                f"{b['thread_wall_s']:.2f} s vs C {c2:.2f} s (limit {limit:.2f} s)",
                b.get("thread_wall_to_limit_paired", b["thread_wall_s"] / limit),
                1.0,
                "wall time" + (f", median of {b['rounds']} paired ratios" if paired else ""),
            )
        )
    ln = data.get("scaling_links")
    if ln is not None:
        by_n = {r["n"]: r for r in ln["rows"]}
        if 2 in by_n:
            rows.append(
                _row(
                    "Lagrange model at n = 2: closed-loop step operations",
                    "<= 1.5x the printed model's",
                    f"{by_n[2]['step_ops']} vs {ln['printed_step_ops']}",
                    by_n[2]["step_ops"] / ln["printed_step_ops"],
                    1.5,
                    "operation count",
                )
            )
        if 6 in by_n:
            r6 = by_n[6]
            rows.append(
                _row(
                    "compile time at n = 6 (cold cache)",
                    "<= 5 s",
                    f"CPU {r6['compile_cpu_s']:.2f} s, wall {r6['compile_s']:.2f} s",
                    r6["compile_cpu_s"] / 5.0,
                    1.0,
                    "CPU time of the compiler",
                )
            )
        if 6 in by_n and 2 in by_n:
            pairs = map(truediv, by_n[6]["run_10s_cpu_each_s"], by_n[2]["run_10s_cpu_each_s"])
            rows.append(
                _row(
                    "10 s compiled run at n = 6 against n = 2",
                    "<= 5x",
                    f"CPU {by_n[6]['run_10s_cpu_s'] * 1e3:.1f} ms vs "
                    f"{by_n[2]['run_10s_cpu_s'] * 1e3:.1f} ms (medians)",
                    statistics.median(pairs),
                    5.0,
                    "CPU time, median of ratios within a round",
                )
            )
    rows += _realtime_rows(data.get("realtime"))
    return rows


def _realtime_rows(rt: dict[str, Any] | None) -> list[Target]:
    """One step of ``RealtimeController`` (``symtdc.realtime.bench``): against its limit in
    µs, and against a CasADi call of the same controller measured in the same run."""
    rows: list[Target] = []
    for r in (rt or {}).get("rows", []):
        what = f"RealtimeController.step, {r['label']}, {r['controller']}"
        cpu, limit = r["step_cpu_s"], r["limit_s"]
        rows.append(
            _row(
                what,
                f"<= {limit * 1e6:g} µs",
                f"CPU {cpu * 1e6:.2f} µs, wall {r['step_s'] * 1e6:.2f} µs ({r['backend']})",
                cpu / limit,
                1.0,
                "CPU time, median of rounds",
            )
        )
        fraction = rt["casadi_fraction"]
        rows.append(
            _row(
                f"{what}, against a CasADi call",
                f"<= 1/{1 / fraction:.0f} of the Function's call",
                f"CPU {cpu * 1e6:.2f} µs vs {r['casadi_cpu_s'] * 1e6:.1f} µs "
                f"(1/{1 / r['to_casadi_cpu']:.0f}); wall {r['step_s'] * 1e6:.2f} µs vs "
                f"{r['casadi_s'] * 1e6:.1f} µs",
                r["to_casadi_cpu"] / fraction,
                1.0,
                "CPU time, medians of rounds in the same run",
            )
        )
    return rows


def render_targets(rows: list[Target]) -> str:
    """The target table as markdown."""
    lines = [
        "| target | limit | measured | ratio | met | judged on |",
        "|---|---|---|---|---|---|",
    ]
    for t in rows:
        ratio = f"{t.ratio:.2f}" if t.limit == 1.0 else f"{t.ratio:.2f}x"
        lines.append(
            f"| {t.name} | {t.target} | {t.measured} | {ratio} | "
            f"{'met' if t.met else '**not met**'} | {t.judged_on} |"
        )
    return "\n".join(lines) + "\n"
