"""The suite behind ``symtdc bench``: every benchmark in one run, against the hand-written
C reference measured in the same run; the target table, a table per item and plots."""

from __future__ import annotations

import importlib.util
import json
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from symtdc._outputs import check_output_dir
from symtdc.benchmark.common import Log, machine
from symtdc.benchmark.memory import peak_rss
from symtdc.benchmark.reference import CONTROLLERS, build_reference
from symtdc.benchmark.scaling import batch_scaling, batch_throughput, horizon_scaling, links_scaling
from symtdc.benchmark.scenario import paper_scenario, ratios
from symtdc.benchmark.startup import cli_startup
from symtdc.benchmark.targets import render_targets, targets


def _plots(data: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    h = data["scaling_horizon"]
    axes[0].loglog(h["time_s"], h["run_cpu_s"], "o-")
    axes[0].set(xlabel="simulated time (s)", ylabel="CPU time (s)",
                title=f"horizon: exponent {h['exponent']:.2f}")  # fmt: skip
    ln = data["scaling_links"]["rows"]
    ns = [r["n"] for r in ln]
    axes[1].loglog(ns, [r["step_ops"] for r in ln], "o-", label="step operations")
    axes[1].loglog(ns, [r["build_s"] * 1e4 for r in ln], "s--", label="build × 1e4 (s)")
    axes[1].loglog(ns, [r["compile_cpu_s"] * 1e3 for r in ln], "d-.", label="compile CPU × 1e3 (s)")
    ran = [r for r in ln if not r["diverged"]]
    axes[1].loglog(
        [r["n"] for r in ran], [r["run_10s_cpu_s"] * 1e5 for r in ran], "^:",
        label="10 s run CPU × 1e5 (s)",
    )  # fmt: skip
    axes[1].set(xlabel="links n", title="links (lagrange, tdc)")
    axes[1].legend(fontsize=7)
    b = data["scaling_batch"]
    axes[2].loglog(b["runs"], b["wall_s"], "o-")
    axes[2].set(xlabel="runs in the sweep", ylabel="wall time (s)",
                title=f"batch: exponent {b['exponent']:.2f}")  # fmt: skip
    path = out / "scaling.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


#: a benchmark the caller adds to the suite: (cache, repeats, quick, log) -> its numbers
Item = Callable[[str, int, bool, Log], dict[str, Any]]


def run_suite(
    out: str | Path,
    *,
    repeats: int = 5,
    quick: bool = False,
    cache: str | None = None,
    log: Log = print,
    items: Mapping[str, Item] | None = None,
) -> Path:
    """Run the whole suite, print the target table, write ``bench.json``, ``bench.md`` and
    ``scaling.png``.

    ``items`` are benchmarks of the parts the core does not import (``symtdc bench``
    passes ``{"realtime": symtdc.realtime.bench.realtime_bench}``): each runs after the
    core's, and its numbers go into ``bench.json`` under its key, where
    :func:`~symtdc.benchmark.targets.targets` judges them."""
    outdir = check_output_dir("bench --out", out)
    if cache is not None:
        check_output_dir("--cache-dir", cache)
    cache = cache or tempfile.mkdtemp(prefix="symtdc-bench-cache-")
    exe = build_reference(tempfile.mkdtemp(prefix="symtdc-bench-c-"))
    data: dict[str, Any] = {"machine": machine(), "quick": quick}
    log(f"machine: {data['machine']['cpu']}, {data['machine']['cores']} cores")
    for ctrl in CONTROLLERS:
        r = paper_scenario(ctrl, repeats, cache, exe)
        r["ratios"] = ratios(r)
        data[f"paper_{ctrl}"] = r
        q = r["ratios"]
        log(
            f"10 s paper run, {ctrl}: C {r['c_cpu_s'] * 1e3:.2f} ms CPU; simulate() "
            f"{q['simulate']['to_c_cpu']:.2f}x, C loop alone {q['kernel']['to_c_cpu']:.2f}x, VM "
            f"{q['vm']['to_c_cpu']:.1f}x, plain Python {q['plain_python']['to_c_cpu']:.0f}x, "
            f"CasADi per-sample loop {q['casadi_loop']['to_c_cpu']:.0f}x the C (CPU)"
        )
    data["startup"] = cli_startup(cache, repeats)
    s = data["startup"]
    log(
        f"{s['command']}: {s['simulate_s']:.3f} s wall ({s['simulate_cpu_s']:.3f} s CPU), "
        f"import casadi, numpy {s['import_s']:.3f} s ({s['import_cpu_s']:.3f} s CPU)"
    )
    if importlib.util.find_spec("mujoco") is not None:  # the extra is installed
        from symtdc.benchmark.mujoco_loop import mujoco_loop

        data["mujoco_loop"] = mj = mujoco_loop(max(1, repeats // 2 if quick else repeats), cache)
        log(
            f"10 s MuJoCo Panda loop ({mj['controller_backend']} controller): CPU "
            f"{mj['loop_cpu_s']:.3f} s, mj_step alone for {mj['mj_steps']} steps "
            f"{mj['mj_step_cpu_s']:.3f} s: {mj['loop_to_mj_step_cpu_paired']:.2f}x"
        )
    runs = 50 if quick else 1000
    data["batch"] = batch_throughput(runs, cache, exe)
    b = data["batch"]
    log(
        f"{runs} Monte Carlo runs: thread {b['thread_wall_s']:.2f} s wall, "
        f"{b['thread_cpu_per_run_s'] * 1e3:.2f} ms CPU per run (C {b['c_cpu_per_run_s'] * 1e3:.2f}"
        f" ms alone, {b['c_two_processes_cpu_per_run_s'] * 1e3:.2f} ms two at once); process "
        f"{b['process_wall_s']:.2f} s; two C processes {b['c_two_processes_wall_s']:.2f} s"
    )
    lengths = [1.0, 3.0, 10.0] if quick else [1.0, 3.0, 10.0, 30.0, 100.0]
    data["scaling_horizon"] = horizon_scaling(lengths, cache, max(1, repeats // 2))
    log(f"horizon scaling exponent {data['scaling_horizon']['exponent']:.3f} on {lengths} s")
    links = [2, 3, 4] if quick else [2, 3, 4, 6, 8, 10, 12]
    data["scaling_links"] = links_scaling(links, cache, repeats)
    for r in data["scaling_links"]["rows"]:
        log(
            f"n = {r['n']:2d}: build {r['build_s']:.2f} s, {r['step_ops']} ops, compile "
            f"{r['compile_cpu_s']:.1f} s CPU ({r['compile_s']:.1f} s wall), 10 s run "
            f"{r['run_10s_cpu_s'] * 1e3:.1f} ms CPU"
        )
    sizes = [10, 30, 100] if quick else [10, 30, 100, 300, 1000]
    data["scaling_batch"] = batch_scaling(sizes, cache)
    bs = data["scaling_batch"]
    log(
        f"batch scaling: {bs['fixed_s']:.2f} s + {bs['per_run_s'] * 1e3:.2f} ms per run; exponent "
        f"{bs['exponent']:.3f} on {sizes}, {bs['exponent_top']:.3f} on the largest three"
    )
    data["memory_10s"] = peak_rss(10.0, 1, cache)
    hour = 60.0 if quick else 3600.0
    data["memory_long"] = peak_rss(hour, 1000, cache)
    for key in ("memory_10s", "memory_long"):
        m = data[key]
        log(
            f"peak RSS {m['seconds_simulated']:g} s run (log every {m['log_every']}): "
            f"{m['peak_rss_mb']:.0f} MB (imports alone {m['imports_rss_mb']:.0f} MB)"
        )
    for key, item in (items or {}).items():
        data[key] = item(cache, repeats, quick, log)
    rows = targets(data)
    data["targets"] = [t.as_dict() for t in rows]
    log("\n" + render_targets(rows))
    files = _plots(data, outdir)
    path = outdir / "bench.json"
    path.write_text(json.dumps(data, indent=2) + "\n")
    (outdir / "bench.md").write_text(render_markdown(data))
    log(f"wrote {path}, {outdir / 'bench.md'}, " + ", ".join(str(f) for f in files))
    return path


def render_markdown(data: dict[str, Any]) -> str:
    """The benchmark tables for docs/performance.md."""
    m = data["machine"]
    lines = [
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}, "
        f"{m['date']}.",
        "",
        "## Targets",
        "",
        render_targets(targets(data)),
        "## The paper's 10 s run, against the hand-written C",
        "",
        "Median per 10 s run, CPU time (wall time in brackets); ratios in CPU time.",
        "",
        "| path | tdc | × C | × plain Python | × VM "
        "| velocity-free | × C | × plain Python | × VM |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    labels = {
        "c": "hand-written C (reference_loop.c, gcc -O3)",
        "kernel": "compiled C loop alone",
        "simulate": "simulate(), compiled, same structure again",
        "vm": "simulate(), CasADi VM, same structure again",
        "plain_python": "plain Python math loop",
        "casadi_loop": "per-sample Python loop over CasADi Functions",
    }
    for key, label in labels.items():
        cells = [label]
        for ctrl in CONTROLLERS:
            r = data[f"paper_{ctrl}"]
            cpu, wall = r[f"{key}_cpu_s"], r[f"{key}_s"]
            cells.append(f"{cpu * 1e3:.2f} ms ({wall * 1e3:.2f} ms)")
            cells += [
                f"{cpu / r['c_cpu_s']:.2f}",
                f"{cpu / r['plain_python_cpu_s']:.3f}",
                f"{cpu / r['vm_cpu_s']:.2f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "| | " + " | ".join(CONTROLLERS) + " |",
        "|---|" + "---|" * len(CONTROLLERS),
        *[
            f"| {label} | "
            + " | ".join(fmt(data[f"paper_{c}"]) for c in CONTROLLERS)
            + " |"
            for label, fmt in (
                ("step operations", lambda r: str(r["step_ops"])),
                ("build of the step", lambda r: f"{r['build_s']:.2f} s"),
                (
                    "cold compile (CPU, wall)",
                    lambda r: f"{r['compile_cpu_s']:.2f} s, {r['compile_s']:.2f} s",
                ),
            )
        ],
    ]
    s, b = data["startup"], data["batch"]
    lines += [
        "",
        f"`{s['command']}`, warm cache, start to exit: {s['simulate_s']:.3f} s wall, "
        f'{s["simulate_cpu_s"]:.3f} s CPU; `python -c "import casadi, numpy"`: '
        f"{s['import_s']:.3f} s wall, {s['import_cpu_s']:.3f} s CPU.",
        "",
        f"{b['runs']} Monte Carlo runs of 10 s (velocity-free, compiled, warm cache, "
        f"{b['workers']} workers): thread pool {b['thread_wall_s']:.2f} s wall, "
        f"{b['thread_cpu_per_run_s'] * 1e3:.2f} ms CPU per run; process pool "
        f"{b['process_wall_s']:.2f} s wall, {b['process_cpu_s'] / b['runs'] * 1e3:.2f} ms CPU "
        f"per run. The C reference: {b['c_cpu_per_run_s'] * 1e3:.2f} ms CPU per run alone; two C "
        f"processes of {b['runs'] // 2} runs each at once: {b['c_two_processes_wall_s']:.2f} s "
        f"wall, {b['c_two_processes_cpu_per_run_s'] * 1e3:.2f} ms CPU per run.",
        "",
        f"Horizon exponent {data['scaling_horizon']['exponent']:.3f}. Sweep wall time "
        f"{data['scaling_batch']['fixed_s']:.2f} s + {data['scaling_batch']['per_run_s'] * 1e3:.2f}"
        f" ms per 1 s run (exponent {data['scaling_batch']['exponent']:.2f} over all sizes, "
        f"{data['scaling_batch']['exponent_top']:.2f} over the largest three). Step "
        f"operations grow as n^{data['scaling_links']['ops_exponent']:.2f}, the compiled run "
        f"time as n^{data['scaling_links']['run_exponent']:.2f} (runs that diverged left out).",
        "",
        "| links n | build | step ops | compile CPU (wall) | 10 s run CPU (wall) | diverged |",
        "|---|---|---|---|---|---|",
        *[
            f"| {r['n']} | {r['build_s']:.2f} s | {r['step_ops']} | {r['compile_cpu_s']:.1f} s "
            f"({r['compile_s']:.1f} s) | {r['run_10s_cpu_s'] * 1e3:.1f} ms "
            f"({r['run_10s_s'] * 1e3:.1f} ms) | {'yes' if r['diverged'] else 'no'} |"
            for r in data["scaling_links"]["rows"]
        ],
        "",
        f"Printed model, same loop, n = 2: {data['scaling_links']['printed_step_ops']} step "
        "operations.",
        "",
        "| run | log every | samples kept | peak RSS | imports alone |",
        "|---|---|---|---|---|",
    ]
    for key in ("memory_10s", "memory_long"):
        r = data[key]
        lines.append(
            f"| {r['seconds_simulated']:g} s | {r['log_every']} | {r['samples_kept']} | "
            f"{r['peak_rss_mb']:.0f} MB | {r['imports_rss_mb']:.0f} MB |"
        )
    lines += _realtime_table(data.get("realtime"))
    return "\n".join(lines) + "\n"


def _realtime_table(rt: dict[str, Any] | None) -> list[str]:
    """One step of ``RealtimeController`` from Python against a CasADi call
    (docs/realtime.md); CPU time, wall time in brackets."""
    if not rt:
        return []
    lines = [
        "",
        "One `RealtimeController.step(y, r)` from a Python loop against one call of the "
        "controller's CasADi Function, same run; CPU time per call (wall time in brackets).",
        "",
        "| arm | controller | backend | step | CasADi call | step / call | ctypes step |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rt["rows"]:
        ct = r.get("ctypes_step_cpu_s")
        ct_cell = "" if ct is None else f"{ct * 1e6:.2f} µs ({r['ctypes_step_s'] * 1e6:.2f} µs)"
        lines.append(
            f"| {r['label']} | {r['controller']} | {r['backend']} | "
            f"{r['step_cpu_s'] * 1e6:.2f} µs ({r['step_s'] * 1e6:.2f} µs) | "
            f"{r['casadi_cpu_s'] * 1e6:.1f} µs ({r['casadi_s'] * 1e6:.1f} µs) | "
            f"1/{1 / r['to_casadi_cpu']:.0f} | {ct_cell} |"
        )
    return lines
