"""Model checks over a sampled box of states, and entry-by-entry model comparison.

Checks (each relative to the size of the terms involved):

* M symmetric and positive definite;
* Mdot - 2C skew-symmetric (Mdot = sum_k dM/dq_k dq_k, built symbolically);
* power balance: d/dt(1/2 dq^T M dq) = dq^T (tau - G - f) along the forward dynamics,
  i.e. Coriolis forces do no work and fd solves M ddq = tau - C dq - G - f;
* G conservative: dG/dq symmetric, so a potential energy with gradient G exists.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from symtdc import _validate as v
from symtdc._outputs import record
from symtdc.errors import DimensionError, ParameterError
from symtdc.models.base import RobotModel
from symtdc.options import option
from symtdc.params import ArmParams

#: Relative tolerance of every identity. The expressions are evaluated in double
#: precision with O(10^2) operations, so rounding stays below ~1e-13 of their scale.
RTOL = 1e-9


@dataclass(frozen=True)
class Box:
    """Sampling box: |q_i| <= q_max (rad), |dq_i| <= dq_max (rad/s), |tau_i| <= tau_max (N m)."""

    q_max: float = option(np.pi, type=float, help="box: |q_i| <= Q_MAX (rad)")
    dq_max: float = option(10.0, type=float, help="box: |dq_i| <= DQ_MAX (rad/s)")
    tau_max: float = option(20.0, type=float, help="box: |tau_i| <= TAU_MAX (N m)")
    samples: int = option(256, type=int, help="states sampled in the box")
    seed: int = option(0, type=int, help="sampling seed")

    def __post_init__(self) -> None:
        for name in ("q_max", "dq_max", "tau_max"):
            v.scalar(name, getattr(self, name), sign="positive")
        v.positive_int("samples", self.samples)
        if self.seed < 0:
            raise ParameterError(f"seed: expected an integer >= 0, got {self.seed}")

    def draw(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples q, dq, tau, each of shape (n, samples)."""
        rng = np.random.default_rng(self.seed)
        shape = (n, self.samples)
        return (
            rng.uniform(-self.q_max, self.q_max, shape),
            rng.uniform(-self.dq_max, self.dq_max, shape),
            rng.uniform(-self.tau_max, self.tau_max, shape),
        )


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one property check: worst relative violation against its tolerance."""

    name: str
    passed: bool
    worst: float
    tolerance: float
    detail: str

    #: Plain-JSON view
    as_dict = record


@dataclass(frozen=True)
class EntryDifference:
    """One matrix or vector entry where two models disagree (1-based paper indices)."""

    entry: str
    max_abs_diff: float
    max_rel_diff: float
    fraction_of_samples: float

    #: Plain-JSON view
    as_dict = record


def _stack(mapped: ca.DM, samples: int) -> np.ndarray:
    """(rows, samples*cols) output of ``Function.map`` -> (samples, rows, cols) array."""
    arr = np.asarray(mapped)
    rows = arr.shape[0]
    return arr.reshape(rows, samples, -1).transpose(1, 0, 2)


def _symbolic_terms(model: RobotModel) -> ca.Function:
    n = model.n
    q, dq, tau = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("tau", n)
    theta = ca.SX.sym("theta", model.theta_layout.size)
    M = model.M(q, theta)
    C = model.C(q, dq, theta)
    G = model.G(q, theta)
    f = model.f(dq, theta)
    Mdot = ca.jtimes(M, q, dq)
    ddq = model.fd(q, dq, tau, theta)
    dK = ca.dot(dq, ca.mtimes(M, ddq)) + 0.5 * ca.dot(dq, ca.mtimes(Mdot, dq))
    work = ca.dot(dq, tau - G - f)
    scale_p = (
        ca.fabs(ca.dot(dq, tau))
        + ca.fabs(ca.dot(dq, G))
        + ca.fabs(ca.dot(dq, f))
        + ca.fabs(0.5 * ca.dot(dq, ca.mtimes(Mdot, dq)))
    )
    dG = ca.jacobian(G, q)
    return ca.Function(
        "terms",
        [q, dq, tau, theta],
        [M, Mdot - 2 * C, dK - work, scale_p, dG, Mdot, C],
        ["q", "dq", "tau", "theta"],
        ["M", "N", "power_residual", "power_scale", "dG", "Mdot", "C"],
    )


def check_properties(
    model: RobotModel, params: ArmParams, box: Box | None = None
) -> list[CheckResult]:
    """Run the four property checks of the module docstring over ``box``.

    Returns
    -------
    list of CheckResult
        One per check, in the order M symmetric, M positive definite, skew, power
        balance, G conservative.
    """
    if params.n != model.n:
        raise DimensionError(
            f"params: model {model.name!r} has {model.n} joints, params have {params.n}"
        )
    box = box or Box()
    qs, dqs, taus = box.draw(model.n)
    out = _symbolic_terms(model).map(box.samples)(qs, dqs, taus, params.pack())
    Ms, Ns, dGs, Mdots, Cs = (_stack(out[i], box.samples) for i in (0, 1, 4, 5, 6))
    res_p = np.abs(np.asarray(out[2]).ravel())
    scale_p = np.asarray(out[3]).ravel() + 1e-300

    m_norm = np.abs(Ms).max(axis=(1, 2)) + 1e-300  # M = 0 (massless links): not PD
    sym = np.abs(Ms - Ms.transpose(0, 2, 1)).max(axis=(1, 2)) / m_norm
    eig_min = np.array([np.linalg.eigvalsh(0.5 * (m + m.T))[0] for m in Ms]) / m_norm
    skew_scale = np.abs(Mdots).max(axis=(1, 2)) + 2 * np.abs(Cs).max(axis=(1, 2)) + 1e-300
    skew = np.abs(Ns + Ns.transpose(0, 2, 1)).max(axis=(1, 2)) / skew_scale
    power = res_p / scale_p
    g_scale = np.abs(dGs).max(axis=(1, 2)) + 1e-300
    curl = np.abs(dGs - dGs.transpose(0, 2, 1)).max(axis=(1, 2)) / g_scale

    def worst_at(vals: np.ndarray) -> str:
        k = int(np.argmax(vals))
        return f"worst at q={np.round(qs[:, k], 4).tolist()}, dq={np.round(dqs[:, k], 4).tolist()}"

    def at_most_tol(name: str, vals: np.ndarray, what: str) -> CheckResult:
        return CheckResult(
            name, bool(vals.max() <= RTOL), float(vals.max()), RTOL, f"{what}; {worst_at(vals)}"
        )

    k_pd = int(np.argmin(eig_min))
    return [
        at_most_tol("M symmetric", sym, "max |M - M^T| / max|M|"),
        CheckResult(
            "M positive definite",
            bool(eig_min.min() > RTOL),
            float(eig_min.min()),
            RTOL,
            "min eigenvalue / max|M| (must exceed the tolerance); "
            f"worst at q={np.round(qs[:, k_pd], 4).tolist()}",
        ),
        at_most_tol("Mdot - 2C skew-symmetric", skew, "max |N + N^T| / (max|Mdot| + 2 max|C|)"),
        at_most_tol(
            "power balance", power, "|d/dt(dq^T M dq / 2) - dq^T (tau - G - f)| / sum of |terms|"
        ),
        at_most_tol("G conservative", curl, "max |dG/dq - (dG/dq)^T| / max|dG/dq|"),
    ]


def compare_models(
    a: RobotModel,
    b: RobotModel,
    params: ArmParams,
    box: Box | None = None,
    rtol: float = RTOL,
    params_b: ArmParams | None = None,
) -> list[EntryDifference]:
    """Compare M, C, G and f of two models entry by entry over ``box``.

    ``params_b`` gives model ``b`` other parameters (default: the same ``params``).

    An entry differs when, at some sample, |a - b| exceeds ``rtol`` times the largest
    magnitude either model gives that entry anywhere in the box (plus 1e-300).

    Returns
    -------
    list of EntryDifference
        Only the differing entries, named like the paper (``M12``, ``C12``, ``G1``).
    """
    if a.n != b.n:
        raise DimensionError(f"models: {a.name!r} has {a.n} joints, {b.name!r} has {b.n}")
    box = box or Box()
    qs, dqs, _ = box.draw(a.n)
    th_a = params.pack()
    th_b = (params_b or params).pack()
    if th_b.size != b.theta_layout.size:
        raise DimensionError(f"params_b: has {(params_b or params).n} links, params {params.n}")
    diffs: list[EntryDifference] = []
    for sym in ("M", "C", "G", "f"):
        fa, fb = getattr(a, sym), getattr(b, sym)
        state = {"M": (qs,), "G": (qs,), "C": (qs, dqs), "f": (dqs,)}[sym]
        va = _stack(fa.map(box.samples)(*state, th_a), box.samples)
        vb = _stack(fb.map(box.samples)(*state, th_b), box.samples)
        rows, cols = fa.size1_out(0), fa.size2_out(0)
        for i in range(rows):
            for j in range(cols):
                x, y = va[:, i, j], vb[:, i, j]
                scale = max(np.abs(x).max(), np.abs(y).max()) + 1e-300
                d = np.abs(x - y)
                bad = d > rtol * scale
                if bad.any():
                    name = f"{sym}{i + 1}{j + 1}" if cols > 1 else f"{sym}{i + 1}"
                    diffs.append(
                        EntryDifference(
                            name, float(d.max()), float(d.max() / scale), float(bad.mean())
                        )
                    )
    return diffs


@dataclass(frozen=True)
class CheckReport:
    """Property checks of one or two models and, for two, their differing entries.

    Attributes
    ----------
    model, against
        Model names (``against`` is None for a single model).
    checks
        Property checks by model name.
    differences
        Differing entries of ``model`` against ``against`` (empty for one model).
    """

    model: str
    against: str | None
    params: ArmParams
    box: Box
    checks: dict[str, list[CheckResult]]
    differences: list[EntryDifference]

    @property
    def clean(self) -> bool:
        """True when every property holds and the two models (if two) agree."""
        props = all(c.passed for cs in self.checks.values() for c in cs)
        return props and not self.differences

    def as_dict(self) -> dict[str, object]:
        """Plain-JSON view (what ``symtdc model check --json`` prints)."""
        out: dict[str, object] = {
            "model": self.model,
            "params": self.params.as_dict(),
            "box": asdict(self.box),
            "checks": {k: [c.as_dict() for c in cs] for k, cs in self.checks.items()},
            "clean": self.clean,
        }
        if self.against is not None:
            out["against"] = self.against
            out["differences"] = [d.as_dict() for d in self.differences]
        return out


def check_report(
    model: RobotModel,
    params: ArmParams,
    box: Box | None = None,
    against: RobotModel | None = None,
    against_params: ArmParams | None = None,
) -> CheckReport:
    """Run :func:`check_properties` on one or two models and :func:`compare_models`.

    ``against_params`` are the second model's parameters (default: ``params``; a URDF
    model and a planar arm have parameters of different layouts).
    """
    box = box or Box()
    checks = {model.name: check_properties(model, params, box)}
    diffs: list[EntryDifference] = []
    if against is not None:
        checks[against.name] = check_properties(against, against_params or params, box)
        diffs = compare_models(model, against, params, box, params_b=against_params)
    return CheckReport(
        model.name, None if against is None else against.name, params, box, checks, diffs
    )
