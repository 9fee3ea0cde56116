"""``symtdc tune``: certified gain tuning by differential evolution.

Each generation of :func:`scipy.optimize.differential_evolution` (``vectorized=True``,
so updating is deferred) is screened and run as one batch:

1. Lemma 1 for the observer's gains (a callable handed in by the caller, so that the
   core never imports :mod:`symtdc.lmi`; the command line passes ``lmi.check_lemma1``),
   and Lemma 2 for M̄ over the trajectory and box of every scenario's arm;
2. the candidates that pass both run every scenario through the sweep machinery
   (:class:`~symtdc.tuning.evaluate.Evaluator`: local processes or Dask);
3. divergence and the peak-torque limit complete the constraints.

A candidate that breaks a constraint is infeasible: the constraints go to
differential evolution as constraints (feasibility rules), not as penalties. Every
evaluated candidate is appended to ``history.csv`` when its generation ends; a rerun with
``resume`` replays the seeded search from that file without simulating again.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from symtdc._outputs import plain, write_atomic
from symtdc.controllers import Gains
from symtdc.errors import ParameterError, SymtdcInputError
from symtdc.experiment import Experiment
from symtdc.lemma2 import MARGIN_TOL, Region, inverse_inertia, worst_norm
from symtdc.memo import Memo
from symtdc.models import build_model
from symtdc.sweep.apply import apply_case
from symtdc.sweep.lock import folder_lock
from symtdc.sweep.spec import Case
from symtdc.tuning.evaluate import Evaluator, Score
from symtdc.tuning.objective import TERMS, Objective
from symtdc.tuning.output import write_convergence, write_gains, write_observer
from symtdc.tuning.space import FreeGain, SearchSpace

#: Lemma 1 as the tuner needs it: gains -> (violation >= 0, 0 when it holds; one line);
#: an attribute ``rule`` (one line), when present, is kept in tune.json and must match on
#: resume
Lemma1Check = Callable[[Gains], tuple[float, str]]
#: constraint components, in the order of the history columns
CONSTRAINTS: tuple[str, ...] = ("lemma1", "lemma2", "diverged", "tau_excess")

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TuneSpec:
    """What to tune, on which scenarios, with which budget.

    Parameters
    ----------
    base
        The experiment (controller, sensing, horizon); its gains are the start and hold
        every gain that is not free.
    free
        The free gains and their bounds.
    objective
        Terms, weights, settling time and torque limit.
    scenarios
        Sweep changes of each scenario (``{}``: the nominal run); the objective averages
        over them.
    generations, popsize
        Budget: differential evolution's ``maxiter`` and ``popsize`` (population =
        popsize × number of free gains).
    seed
        Seed of the search (the scenarios carry their own noise seeds).
    start
        Gain values for the start member (e.g. a certified observer design); default the
        base gains.
    """

    base: Experiment
    free: tuple[FreeGain, ...]
    objective: Objective = field(default_factory=Objective)
    scenarios: tuple[Mapping[str, Any], ...] = ({},)
    generations: int = 20
    popsize: int = 8
    seed: int = 0
    start: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        for label, value in (("generations", self.generations), ("popsize", self.popsize)):
            if not (isinstance(value, int) and value >= 1):
                raise ParameterError(f"--{label}: expected a positive integer, got {value!r}")
        if self.seed < 0:
            raise ParameterError(f"--seed: expected an integer >= 0, got {self.seed}")
        if not self.scenarios:
            raise ParameterError("tune: no scenarios")

    def check(self, resolved: Any, workers: int | None, settle_given: bool = True) -> None:
        """Refuse a tune that cannot count or would run too long, before any folder is
        made: free gains the resolved gains do not have (:class:`SearchSpace`), a
        settling time at or past the horizon when it counts (given explicitly,
        or with ``e_max`` among the terms: no sample would be "after settling"), and
        the runs' time (:func:`symtdc._validate.check_tune`: popsize x free gains
        candidates on every scenario, for the initial population and each generation).
        """
        from symtdc._validate import check_tune, run_seconds

        SearchSpace(self.free, resolved.gains)
        settle, horizon = self.objective.settle, self.base.settings.time
        if settle >= horizon and (settle_given or "e_max" in self.objective.weights):
            raise ParameterError(
                f"--settle: e_max counts after {settle:g} s{'' if settle_given else ' (default)'}"
                f", at or past the horizon --time {horizon:g} s: no sample would count; give "
                "--settle below --time"
            )
        s = resolved.settings
        m = s.integrator.substeps if s.integrator.name == "rk" else 4
        runs = self.popsize * len(self.free) * (self.generations + 1) * len(self.scenarios)
        one = run_seconds(s.samples, m, resolved.params.n, s.compiled)
        check_tune(runs, one, workers or os.cpu_count() or 1)

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON view (written to tune.json and compared on resume)."""
        return plain(
            {
                "experiment": self.base.as_dict(),
                "free": [dataclasses.asdict(f) for f in self.free],
                "objective": self.objective.as_dict(),
                "scenarios": [dict(s) for s in self.scenarios],
                "generations": self.generations,
                "popsize": self.popsize,
                "seed": self.seed,
                "start": dict(self.start or {}),
            }
        )


@dataclass
class Record:
    """One evaluated candidate."""

    generation: int
    x: tuple[float, ...]
    violation: dict[str, float]
    terms: dict[str, float]
    objective: float
    note: str = ""

    @property
    def feasible(self) -> bool:
        return all(v <= 0 for v in self.violation.values())


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found and wrote."""

    out: Path
    gains: Gains
    best: Record
    start: Record
    generations: int
    evaluations: int
    simulated: int
    seconds: float
    files: list[Path]

    @property
    def feasible(self) -> bool:
        return self.best.feasible

    @property
    def improvement(self) -> float:
        """Start objective / tuned objective (> 1: better)."""
        return self.start.objective / self.best.objective if self.best.objective > 0 else math.inf


class _Search:
    """The screening, running and bookkeeping behind the constraint and objective."""

    def __init__(
        self,
        spec: TuneSpec,
        evaluator: Evaluator,
        lemma1: Lemma1Check | None,
        history: Path,
    ) -> None:
        self.spec, self.evaluator, self.lemma1 = spec, evaluator, lemma1
        res = spec.base.resolve()
        self.res = res
        self.n = res.params.n
        self.space = SearchSpace(spec.free, res.gains)
        self.history = history
        self.cache: dict[tuple[float, ...], Record] = {}
        self.generation = 0
        self.simulated = 0
        self.t0 = time.perf_counter()
        #: Lemma 1 by the observer's gains (the law's gains do not enter it)
        self._lemma1: Memo[tuple[float, str]] = Memo("tuning Lemma 1", 4096)
        model = res.model if res.model is not None else build_model(res.model_spec, self.n)
        region = Region(
            time=spec.base.settings.time, step=max(spec.base.settings.h, 5e-3), samples=500
        )
        arms = {}
        for i, sc in enumerate(spec.scenarios):
            try:
                ci = apply_case(Case(i, sc), res.params, res.gains, self.n)
            except SymtdcInputError as exc:
                raise ParameterError(f"tune scenario {i}: {exc}") from None
            arms[repr(ci.params)] = (ci.params, ci.reference or res.reference)
        self.minv = np.concatenate(
            [inverse_inertia(model, p, ref, region) for p, ref in arms.values()]
        )

    # -- screening --------------------------------------------------------------------
    def screen(self, gains: Gains) -> tuple[float, float, str]:
        """Lemma 1 and Lemma 2 violations of ``gains``, and a note."""
        notes = []
        v1 = 0.0
        check = self.lemma1
        if check is not None and hasattr(gains, "observer"):
            key = tuple(np.asarray(gains.observer.pack(), dtype=float).tolist())  # type: ignore[attr-defined]
            v1, text = self._lemma1.get(key, lambda: check(gains))
            if v1 > 0:
                notes.append(text)
        worst = worst_norm(self.minv, gains.values()["Mbar"])  # type: ignore[arg-type]
        v2 = max(0.0, worst - (1.0 - MARGIN_TOL))
        if v2 > 0:
            notes.append(f"Lemma 2 fails (worst {worst:.4f})")
        return v1, v2, "; ".join(notes)

    # -- one generation -------------------------------------------------------------
    def evaluate(self, X: np.ndarray) -> list[Record]:
        """Records of the candidates (rows of X), simulating only the new ones."""
        keys = [tuple(float(v) for v in row) for row in X]
        new = [k for k in dict.fromkeys(keys) if k not in self.cache]
        if new:
            self._run(new)
        if len(keys) > 1:  # a population; single points are scipy's probes and checks
            self.generation += 1
        return [self.cache[k] for k in keys]

    def _run(self, keys: list[tuple[float, ...]]) -> None:
        S = len(self.spec.scenarios)
        pending: dict[int, tuple[tuple[float, ...], float, float, str]] = {}
        records: list[Record] = []
        cases: list[Case] = []
        for j, key in enumerate(keys):
            try:
                gains = self.space.gains(key)
            except SymtdcInputError as exc:  # e.g. a gain outside its own validity
                records.append(self._infeasible(key, 1.0, 1.0, str(exc)))
                continue
            v1, v2, note = self.screen(gains)
            if v1 > 0 or v2 > 0:
                records.append(self._infeasible(key, v1, v2, note))
                continue
            pending[j] = (key, v1, v2, note)
            ch = self.space.changes(key)
            cases += [Case(j * S + s, {**sc, **ch}) for s, sc in enumerate(self.spec.scenarios)]
        scores = self.evaluator.run(cases)
        self.simulated += len(cases)
        by: dict[int, list[Score]] = {}
        for sc in scores:
            by.setdefault(sc.case // S, []).append(sc)
        for j, (key, v1, v2, note) in pending.items():
            records.append(self._scored(key, v1, v2, note, by[j]))
        for r in records:
            self.cache[r.x] = r
        append_history(self.history, self.space, records)

    def _infeasible(self, key: tuple[float, ...], v1: float, v2: float, note: str) -> Record:
        viol = {"lemma1": v1, "lemma2": v2, "diverged": 1.0, "tau_excess": 0.0}
        nan = {t: math.nan for t in TERMS}
        return Record(self.generation, key, viol, nan, math.inf, note)

    def _scored(self, key, v1, v2, note, scores: list[Score]) -> Record:  # type: ignore[no-untyped-def]
        T = self.spec.base.settings.time
        div = [1.0 - (s.diverged_at or T) / T + (1e-3 if s.status != "ok" else 0.0) for s in scores]
        invalid = [s.status for s in scores if s.status.startswith("invalid")]
        terms = self.spec.objective.terms([s.metrics for s in scores])
        limit = self.spec.objective.tau_limit
        peak = max(max(s.metrics["tau_peak"]) for s in scores)
        excess = max(0.0, peak / limit - 1.0) if limit is not None and math.isfinite(peak) else 0.0
        if not math.isfinite(peak) and limit is not None:
            excess = 1.0
        viol = {"lemma1": v1, "lemma2": v2, "diverged": float(np.mean(div)), "tau_excess": excess}
        if invalid:
            viol["diverged"], note = 1.0, invalid[0]
        feasible = all(v <= 0 for v in viol.values())
        value = self.spec.objective.value(terms) if feasible else math.inf
        if viol["diverged"] > 0 and not invalid:
            note = "diverged in " + ", ".join(
                f"scenario {s.case % len(self.spec.scenarios)}" for s in scores if s.status != "ok"
            )
        return Record(self.generation, key, viol, terms, value, note)


def tune(
    spec: TuneSpec,
    out: str | Path,
    *,
    lemma1: Lemma1Check | None = None,
    backend: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    finish: Callable[[TuneResult], list[Path]] | None = None,
) -> TuneResult:
    """Tune the free gains of ``spec`` and write the results into ``out``.

    ``finish``, if given, is called with the result while the folder is still locked, and
    returns the files it wrote there (``symtdc tune``'s final checks), which join the
    result's ``files``.

    Writes ``tune.json`` (the spec, then the result), ``history.csv`` (every candidate),
    ``gains.json`` (the tuned gains), ``observer.json`` (the observer's, when there is one),
    ``convergence.png``. Raises
    :class:`~symtdc.errors.ParameterError` for bad input (before any run), and when
    ``out`` holds another tuning run (or any run without ``resume``), or another process
    holds its lock (:func:`symtdc.sweep.lock.folder_lock`).
    """
    t0 = time.perf_counter()
    outdir = Path(out)
    spec_file, history = outdir / "tune.json", outdir / "history.csv"
    # the Lemma 1 rule is part of what a resume must match: a history screened under
    # another rule (e.g. without the sampled-data condition) is not replayed
    spec_d = spec.as_dict() | {"lemma1": getattr(lemma1, "rule", None)}
    if outdir.exists() and not outdir.is_dir():
        raise ParameterError(f"--out: {outdir} exists and is not a directory")
    _check_folder(spec_file, history, spec_d, resume)  # before any work
    settle = spec.objective.settle if spec.objective.needs_traces else None
    evaluator = Evaluator(spec.base, backend, workers, scheduler, settle)
    try:
        search = _Search(spec, evaluator, lemma1, history)  # validates the base
        outdir.mkdir(parents=True, exist_ok=True)
        with folder_lock(outdir, "tune"):  # one writer; again, now that it is ours
            _check_folder(spec_file, history, spec_d, resume)
            _write_json(spec_file, {"spec": spec_d})
            if resume:
                for rec in read_history(history, search.space.names):
                    search.cache[rec.x] = rec
            result = _run_de(search, search.space.start(spec.start))
            best = search.cache[tuple(float(v) for v in result.x)]
            start = _start_record(search)
            gains = search.space.gains(best.x)
            ctrl = spec.base.controller
            files = [spec_file, history,
                     write_gains(outdir / "gains.json", ctrl, gains, best, spec),
                     write_convergence(outdir / "convergence.png", history, ctrl)]  # fmt: skip
            observer = write_observer(outdir / "observer.json", gains)
            if observer is not None:
                files.append(observer)
            res = TuneResult(outdir, gains, best, start, search.generation, len(search.cache),
                             search.simulated, time.perf_counter() - t0, files)  # fmt: skip
            _write_json(spec_file, {"spec": spec_d, "result": result_dict(res, search.space)})
            if finish is not None:  # written under the lock, as every other file of the run
                res = dataclasses.replace(res, files=[*res.files, *finish(res)])
    finally:
        evaluator.close()
    return res


def _check_folder(spec_file: Path, history: Path, spec_d: Mapping[str, Any], resume: bool) -> None:
    """Refuse a folder with a history unless resuming, and a resume of another spec."""
    if history.exists() and not resume:
        raise ParameterError(
            f"tune: {history} exists; pass --resume to continue it, or another --out"
        )
    if resume and spec_file.exists():
        old = json.loads(spec_file.read_text()).get("spec")
        if old != spec_d:
            raise ParameterError(f"tune --resume: {spec_file} describes another tuning run")


def _run_de(search: _Search, x0: np.ndarray) -> Any:
    spec = search.spec
    G = spec.generations

    def constraint(X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X.T if X.ndim == 2 else X[None, :])  # (S, N)
        recs = search.evaluate(X)
        if len(recs) == 1:
            return np.array([[recs[0].violation[c]] for c in CONSTRAINTS])
        feas = [r for r in recs if r.feasible]
        best = min((r.objective for r in search.cache.values() if r.feasible), default=math.inf)
        el = time.perf_counter() - search.t0
        gen = search.generation - 1  # 0: the initial population, then generations 1..G
        frac = min(1.0, (gen + 1) / (G + 1))
        bar = "#" * int(20 * frac) + "." * (20 - int(20 * frac))
        log.info(
            "[%s] %s: %d/%d feasible, best J = %.6g, %.0f s, eta %.0f s",
            bar, generation_label(gen, G), len(feas), len(recs), best, el, el / frac - el,
        )  # fmt: skip
        return np.array([[r.violation[c] for r in recs] for c in CONSTRAINTS])

    def objective(X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X.T if X.ndim == 2 else X[None, :])
        return np.array([search.cache[tuple(float(v) for v in row)].objective for row in X])

    lb = np.full(len(CONSTRAINTS), -np.inf)
    ub = np.zeros(len(CONSTRAINTS))
    return differential_evolution(
        objective,
        search.space.bounds(),
        maxiter=G,
        popsize=spec.popsize,
        rng=np.random.default_rng(spec.seed),
        polish=False,
        tol=0.0,
        atol=0.0,
        init="latinhypercube",
        x0=x0,
        vectorized=True,
        updating="deferred",
        constraints=NonlinearConstraint(constraint, lb, ub),
    )


def generation_label(gen: int, total: int) -> str:
    """How progress names population ``gen`` of a search of ``total`` generations:
    differential evolution evaluates an initial population, then ``total`` generations."""
    if gen == 0:
        return f"initial population (then {total} generations)"
    return f"generation {gen}/{total}"


def _start_record(search: _Search) -> Record:
    """The base gains (unclipped) on the same scenarios: the reference for improvement."""
    gains = search.res.gains
    v1, v2, note = search.screen(gains)
    S = len(search.spec.scenarios)
    cases = [Case(s, dict(sc)) for s, sc in enumerate(search.spec.scenarios)]
    scores = search.evaluator.run(cases)
    search.simulated += S
    rec = search._scored((), v1, v2, note, scores)
    # the objective of the start gains is reported even where they break a constraint
    rec.objective = search.spec.objective.value(rec.terms)
    return rec


def result_dict(res: TuneResult, space: SearchSpace) -> dict[str, Any]:
    """The result part of tune.json."""

    def rec(r: Record) -> dict[str, Any]:
        return {"feasible": r.feasible, "objective": r.objective, "terms": r.terms,
                "violation": r.violation, "note": r.note}  # fmt: skip

    return {
        "feasible": res.feasible,
        "gains": plain(res.gains.values()),
        "free": space.changes(res.best.x),
        "best": rec(res.best),
        "start": rec(res.start),
        "improvement": res.improvement,
        "generations": res.generations,
        "evaluations": res.evaluations,
        "simulated_runs": res.simulated,
        "seconds": res.seconds,
    }


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    write_atomic(path, json.dumps(plain(data), indent=2, default=str) + "\n")


HISTORY_HEAD = ["generation", "feasible", "objective", *CONSTRAINTS, *TERMS, "note"]


def append_history(path: Path, space: SearchSpace, records: Sequence[Record]) -> None:
    """Append one generation's records in one write (with the header on a new file).

    Columns: generation, feasible, objective, the search variables ``x_NAME`` (log10 of
    the gain for log-scaled bounds; exact, for resuming), the gains, the constraint
    violations, the objective's terms and a note.
    """
    names = space.names
    new = not path.exists() or path.stat().st_size == 0
    buf = io.StringIO()
    w = csv.writer(buf)
    if new:
        w.writerow([*HISTORY_HEAD[:3], *(f"x_{k}" for k in names), *names, *HISTORY_HEAD[3:]])
    for r in records:
        values = [f"{v:.10g}" for v in space.changes(r.x).values()]
        w.writerow([r.generation, int(r.feasible), repr(r.objective), *(repr(x) for x in r.x),
                    *values, *(repr(r.violation[c]) for c in CONSTRAINTS),
                    *(repr(r.terms[t]) for t in TERMS), r.note])  # fmt: skip
    with open(path, "a", newline="") as fh:
        fh.write(buf.getvalue())
        fh.flush()
        os.fsync(fh.fileno())


def read_history(path: Path, names: Sequence[str]) -> list[Record]:
    """Records of ``history.csv``; a torn last line (a kill mid-write) is dropped."""
    if not path.exists():
        return []
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            try:
                x = tuple(float(row[f"x_{k}"]) for k in names)
                viol = {c: float(row[c]) for c in CONSTRAINTS}
                terms = {t: float(row[t]) for t in TERMS}
                rec = Record(int(row["generation"]), x, viol, terms, float(row["objective"]),
                             row.get("note") or "")  # fmt: skip
            except (KeyError, TypeError, ValueError):
                continue
            out.append(rec)
    return out
