"""The suite behind ``symtdc bench``: every benchmark in one run, a table and plots."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

from symtdc._outputs import check_output_dir
from symtdc.benchmark.common import Log, machine
from symtdc.benchmark.memory import peak_rss
from symtdc.benchmark.scaling import batch_scaling, batch_throughput, horizon_scaling, links_scaling
from symtdc.benchmark.scenario import paper_scenario


def _plots(data: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    h = data["scaling_horizon"]
    axes[0].loglog(h["time_s"], h["run_s"], "o-")
    axes[0].set(xlabel="simulated time (s)", ylabel="wall time (s)",
                title=f"horizon: exponent {h['exponent']:.2f}")  # fmt: skip
    ln = data["scaling_links"]["rows"]
    ns = [r["n"] for r in ln]
    axes[1].loglog(ns, [r["step_ops"] for r in ln], "o-", label="step operations")
    axes[1].loglog(ns, [r["build_s"] * 1e4 for r in ln], "s--", label="build time × 1e4 (s)")
    axes[1].loglog(ns, [r["compile_s"] * 1e3 for r in ln], "d-.", label="compile time × 1e3 (s)")
    axes[1].loglog(ns, [r["run_1s_s"] * 1e6 for r in ln], "^:", label="1 s run × 1e6 (s)")
    axes[1].set(xlabel="links n", title="links")
    axes[1].legend(fontsize=7)
    b = data["scaling_batch"]
    axes[2].loglog(b["runs"], b["wall_s"], "o-")
    axes[2].set(xlabel="runs in the sweep", ylabel="wall time (s)",
                title=f"batch: exponent {b['exponent']:.2f}")  # fmt: skip
    files.append(out / "scaling.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files


def run_suite(
    out: str | Path,
    *,
    repeats: int = 5,
    quick: bool = False,
    cache: str | None = None,
    log: Log = print,
) -> Path:
    """Run the whole suite, print a table, write ``bench.json``, ``bench.md`` and plots."""
    outdir = check_output_dir("bench --out", out)
    if cache is not None:
        check_output_dir("--cache-dir", cache)
    cache = cache or tempfile.mkdtemp(prefix="symtdc-bench-cache-")
    data: dict[str, Any] = {"machine": machine(), "quick": quick}
    log(f"machine: {data['machine']['cpu']}, {data['machine']['cores']} cores")
    for ctrl in ("tdc", "velocity-free"):
        r = paper_scenario(ctrl, repeats, cache)
        data[f"paper_{ctrl}"] = r
        log(
            f"10 s paper run, {ctrl}: loop {r['python_loop_s']:.3f} s, VM {r['vm_s']:.4f} s "
            f"({r['vm_speedup']:.0f}x), compiled {r['compiled_s']:.4f} s "
            f"({r['compiled_speedup']:.0f}x; compile {r['compile_s']:.2f} s)"
        )
    runs = 50 if quick else 1000
    data["batch"] = batch_throughput(runs, cache)
    b = data["batch"]
    log(
        f"{runs} Monte Carlo runs: process {b['process_wall_s']:.1f} s "
        f"({b['process_runs_per_s']:.0f} runs/s), thread {b['thread_wall_s']:.1f} s "
        f"({b['thread_runs_per_s']:.0f} runs/s), compile included"
    )
    lengths = [1.0, 3.0, 10.0] if quick else [1.0, 3.0, 10.0, 30.0, 100.0]
    data["scaling_horizon"] = horizon_scaling(lengths, cache, max(1, repeats // 2))
    log(f"horizon scaling exponent {data['scaling_horizon']['exponent']:.3f} on {lengths} s")
    links = [2, 3, 4] if quick else [2, 3, 4, 6, 8, 10, 12]
    data["scaling_links"] = links_scaling(links, cache)
    for r in data["scaling_links"]["rows"]:
        log(
            f"n = {r['n']:2d}: build {r['build_s']:.2f} s, {r['step_ops']} ops, compile "
            f"{r['compile_s']:.1f} s, 1 s run {r['run_1s_s'] * 1e3:.1f} ms"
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
    files = _plots(data, outdir)
    path = outdir / "bench.json"
    path.write_text(json.dumps(data, indent=2) + "\n")
    (outdir / "bench.md").write_text(render_markdown(data))
    log(f"wrote {path}, {outdir / 'bench.md'}, " + ", ".join(str(f) for f in files))
    return path


def render_markdown(data: dict[str, Any]) -> str:
    """The benchmark table for docs/performance.md."""
    m = data["machine"]
    lines = [
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}, "
        f"{m['date']}.",
        "",
        "| 10 s paper run | (a) Python loop | (b) VM | (c) compiled | (b)/(a) speed-up | "
        "(c)/(a) speed-up | compile | compiled mapaccum | step ops |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for ctrl in ("tdc", "velocity-free"):
        r = data[f"paper_{ctrl}"]
        lines.append(
            f"| {ctrl} | {r['python_loop_s']:.3f} s | {r['vm_s']:.4f} s | {r['compiled_s']:.4f} s "
            f"| {r['vm_speedup']:.0f}× | {r['compiled_speedup']:.0f}× | {r['compile_s']:.2f} s "
            f"| {r['compiled_mapaccum_s']:.4f} s | {r['step_ops']} |"
        )
    b = data["batch"]
    lines += [
        "",
        f"{b['runs']} Monte Carlo runs of 10 s (velocity-free, compile included): process pool "
        f"{b['process_wall_s']:.1f} s ({b['process_runs_per_s']:.0f} runs/s), CasADi thread "
        f"map {b['thread_wall_s']:.1f} s ({b['thread_runs_per_s']:.0f} runs/s).",
        "",
        f"Horizon exponent {data['scaling_horizon']['exponent']:.3f}. Sweep wall time "
        f"{data['scaling_batch']['fixed_s']:.2f} s + {data['scaling_batch']['per_run_s'] * 1e3:.2f}"
        f" ms per 1 s run (exponent {data['scaling_batch']['exponent']:.2f} over all sizes, "
        f"{data['scaling_batch']['exponent_top']:.2f} over the largest three). Step "
        f"operations grow as n^{data['scaling_links']['ops_exponent']:.2f}, the compiled run "
        f"time as n^{data['scaling_links']['run_exponent']:.2f}.",
        "",
        "| links n | build | step ops | compile | 1 s run (compiled) |",
        "|---|---|---|---|---|",
        *[
            f"| {r['n']} | {r['build_s']:.2f} s | {r['step_ops']} | {r['compile_s']:.1f} s | "
            f"{r['run_1s_s'] * 1e3:.1f} ms |"
            for r in data["scaling_links"]["rows"]
        ],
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
    return "\n".join(lines) + "\n"
