"""Item 4 of the suite: peak memory of a run, each in a fresh process."""

from __future__ import annotations

import subprocess
import sys
import time

# VmHWM, the peak RSS of this process image: ru_maxrss would include the parent's
# memory at fork time, which Linux carries over the exec
_HWM = """
def _peak_kb():
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        pass
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
"""
_RSS = (
    _HWM
    + """
from symtdc.experiment import Experiment
exp = Experiment.from_fields(
    controller="velocity-free", time={T}, compiled=True, log_every={every}
)
r = exp.run(cache={cache!r})
print(_peak_kb(), r.t.size)
"""
)


def peak_rss(seconds: float, log_every: int, cache: str) -> dict[str, float]:
    """Item 4: peak RSS (MB) of one run in a fresh process."""
    code = _RSS.format(T=seconds, every=log_every, cache=cache)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    kb, kept = out.stdout.split()
    base = subprocess.run(
        [sys.executable, "-c", _HWM + "import symtdc.experiment\nprint(_peak_kb())"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return {
        "seconds_simulated": seconds,
        "log_every": log_every,
        "samples_kept": int(kept),
        "peak_rss_mb": int(kb) / 1024,
        "imports_rss_mb": int(base.stdout) / 1024,
        "wall_s": time.perf_counter() - t0,
    }
