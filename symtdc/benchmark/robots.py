"""URDF models: agreement with Pinocchio and the cost targets of the URDF issue, in one run.

1. Agreement: rnea, crba, aba and computeGeneralizedGravity (and nonLinearEffects) of
   Pinocchio against ours on 1,000 random states of the Panda and the UR5; max over
   entries of |ours - pin| / max|pin| (target 1e-10).
2. Cost: SX instructions of forward dynamics (ABA) on serial chains of n = 2 ... 24
   links (URDFs generated here, axes alternating z, y, x, with offsets and full
   inertias): the fitted exponent of ops against n (target: linear); the Panda's fd
   (target <= 2,500).
3. Compile time of the Panda closed-loop step (velocity-free, RK4 x 4), fresh cache
   (target <= 10 s).
4. The compiled 10 s Panda run (10,000 samples x RK4 x 4 = 160,000 fd evaluations)
   against the same number of ``pin.aba`` calls from a Python loop (target <= 0.25).

    python -m symtdc.benchmark.robots [--states 1000] [--json out/bench_robots.json]

Needs the robots extra (pip install '.[robots]') and gcc.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from symtdc.benchmark.common import wall_and_cpu
from symtdc.models.urdf import import_pinocchio, load_pinocchio, load_urdf
from symtdc.models.urdf.robots import ROBOTS, load_robot, robot_urdf

AXES = ("0 0 1", "0 1 0", "1 0 0")
#: instructions that are not arithmetic (the core does not import symtdc.codegen's count)
_NOT_ARITHMETIC = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}


def arithmetic(fn: ca.Function) -> int:
    """Instructions of an SX Function that compute something (no inputs, outputs, constants)."""
    return sum(fn.instruction_id(k) not in _NOT_ARITHMETIC for k in range(fn.n_instructions()))


def chain_urdf(n: int) -> str:
    """A serial chain of n revolute links with offsets, rotated frames and full inertias."""
    parts = ['<?xml version="1.0"?>', f'<robot name="chain{n}">', '  <link name="l0"/>']
    for i in range(1, n + 1):
        parts += [
            f'  <joint name="j{i}" type="revolute">',
            f'    <parent link="l{i - 1}"/><child link="l{i}"/>',
            f'    <origin xyz="0.02 0.01 0.3" rpy="{0.1 * i:.2f} 0.2 0.3"/>',
            f'    <axis xyz="{AXES[i % 3]}"/>',
            '    <limit lower="-3" upper="3" effort="100" velocity="5"/>',
            "  </joint>",
            f'  <link name="l{i}"><inertial><origin xyz="0.01 0.02 0.15" rpy="0 0 0"/>',
            f'    <mass value="{1.0 + 0.1 * i:.2f}"/>',
            '    <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.001" izz="0.01"/>',
            "  </inertial></link>",
        ]
    parts.append("</robot>")
    return "\n".join(parts)


def _pin_q(pm, q):
    return np.concatenate(
        [[np.cos(x), np.sin(x)] if pm.joints[i + 1].nq == 2 else [x] for i, x in enumerate(q)]
    )


def agreement(name: str, states: int) -> dict[str, float]:
    """Worst relative disagreement of each algorithm over ``states`` random states."""
    pin = import_pinocchio()
    r = ROBOTS[name]
    model = load_robot(name)
    pm = load_pinocchio(robot_urdf(name), r.locked, r.q_locked or None)
    pd = pm.createData()
    th = model.theta_default.copy()
    lay = model.theta_layout
    th[lay.slice("Fc")] = th[lay.slice("Fv")] = 0.0  # Pinocchio has no friction
    n = model.n
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(model.limits.lower), model.limits.lower, -np.pi)
    hi = np.where(np.isfinite(model.limits.upper), model.limits.upper, np.pi)
    Q = rng.uniform(lo[:, None], hi[:, None], (n, states))
    DQ, DDQ, TAU = (rng.uniform(-s, s, (n, states)) for s in (3.0, 10.0, 50.0))
    ours = {
        "rnea": np.asarray(model.id.map(states)(Q, DQ, DDQ, th)),
        "crba": np.asarray(model.M.map(states)(Q, th)).reshape(n, states, n),
        "aba": np.asarray(model.fd.map(states)(Q, DQ, TAU, th)),
        "computeGeneralizedGravity": np.asarray(model.G.map(states)(Q, th)),
        "nonLinearEffects": np.asarray(model.bias.map(states)(Q, DQ, th)),
    }
    worst = dict.fromkeys(ours, 0.0)
    for k in range(states):
        q = _pin_q(pm, Q[:, k])
        M = pin.crba(pm, pd, q)
        ref = {
            "rnea": pin.rnea(pm, pd, q, DQ[:, k], DDQ[:, k]),
            "crba": np.triu(M) + np.triu(M, 1).T,
            "aba": pin.aba(pm, pd, q, DQ[:, k], TAU[:, k]),
            "computeGeneralizedGravity": pin.computeGeneralizedGravity(pm, pd, q),
            "nonLinearEffects": pin.nonLinearEffects(pm, pd, q, DQ[:, k]),
        }
        for key, val in ref.items():
            mine = ours[key][:, k, :] if key == "crba" else ours[key][:, k]
            err = np.abs(mine - val).max() / np.abs(val).max()
            worst[key] = max(worst[key], float(err))
    return worst


def chain_cost(ns: list[int]) -> dict[str, object]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            path = Path(tmp) / f"chain{n}.urdf"
            path.write_text(chain_urdf(n))
            m = load_urdf(path)
            rows.append(
                {"n": n, "fd_instructions": m.fd.n_instructions(),
                 "fd_arithmetic": arithmetic(m.fd),
                 "M_instructions": m.M.n_instructions(), "id_instructions": m.id.n_instructions()}
            )  # fmt: skip
    n = np.array([r["n"] for r in rows], dtype=float)
    ops = np.array([r["fd_instructions"] for r in rows], dtype=float)
    big = n >= 6  # past the first links, whose zero velocity and gravity-only base fold
    slope = float(np.polyfit(np.log(n[big]), np.log(ops[big]), 1)[0])
    a, b = np.polyfit(n[big], ops[big], 1)
    resid = float(np.max(np.abs(a * n[big] + b - ops[big]) / ops[big]))
    per_link = [r["fd_instructions"] / r["n"] for r in rows]
    return {"rows": rows, "fd_exponent": slope, "fd_per_link": per_link,
            "fd_line": [float(a), float(b)], "fd_line_residual": resid}  # fmt: skip


def panda_loop(cache: str) -> dict[str, float]:
    from symtdc.experiment import Experiment
    from symtdc.simulation.compiled import compile_loop
    from symtdc.simulation.loop import build_closed_loop, observed_step
    from symtdc.simulation.result import initial

    exp = Experiment.from_fields(controller="velocity-free", robot="panda", time=10.0)
    t0 = time.perf_counter()
    ctrl, model, res = exp.build()
    loop = build_closed_loop(ctrl, model, res.reference, res.settings)
    build = time.perf_counter() - t0
    native, compiled = compile_loop(observed_step(loop), cache)  # the loop simulate() runs
    s0, U = loop.initial_state(res.params), np.asfortranarray(loop.inputs())
    p, th, lim = ctrl.p.copy(), res.params.pack(), np.array([res.settings.divergence_limit])
    s = s0.copy()
    assert native.run(s, U, p, th, lim, initial(ctrl.n)) == U.shape[1] and np.isfinite(s).all()
    run = wall_and_cpu(lambda: native.run(s0.copy(), U, p, th, lim, initial(ctrl.n)), 3)[0]
    evals = U.shape[1] * res.settings.integrator.substeps * 4  # RK4: 4 stages
    pin = import_pinocchio()
    r = ROBOTS["panda"]
    pm = load_pinocchio(robot_urdf("panda"), r.locked, r.q_locked)
    pd = pm.createData()
    rng = np.random.default_rng(1)
    q, v, tau = rng.uniform(-1, 1, (3, 7))
    t0 = time.perf_counter()
    for _ in range(evals):
        pin.aba(pm, pd, q, v, tau)
    pin_s = time.perf_counter() - t0
    return {
        "fd_instructions": model.fd.n_instructions(),
        "fd_arithmetic": arithmetic(model.fd),
        "step_instructions": loop.step.n_instructions(),
        "build_s": build,
        "compile_s": compiled.seconds,
        "run_10s_s": run,
        "fd_evaluations": evals,
        "pin_aba_python_loop_s": pin_s,
        "ratio": run / pin_s,
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--states", type=int, default=1000)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    out: dict[str, object] = {}
    print(f"agreement with Pinocchio, {args.states} random states (target 1e-10):")
    for name in ("panda", "ur5"):
        w = agreement(name, args.states)
        out[f"agreement_{name}"] = w
        print(f"  {name:<6}" + "  ".join(f"{k} {v:.1e}" for k, v in w.items()))
    ns = [2, 3, 4, 6, 8, 12, 16, 24]
    cost = chain_cost(ns)
    out["chain"] = cost
    print("forward dynamics (ABA) on serial chains:")
    print(f"  {'n':>3}{'fd instr':>10}{'fd arith':>10}{'per link':>10}{'M instr':>9}")
    for row, per in zip(cost["rows"], cost["fd_per_link"], strict=True):  # type: ignore[arg-type]
        print(
            f"  {row['n']:>3}{row['fd_instructions']:>10}{row['fd_arithmetic']:>10}"
            f"{per:>10.1f}{row['M_instructions']:>9}"
        )
    a, b = cost["fd_line"]  # type: ignore[misc]
    print(
        f"  n >= 6: fd instructions = {a:.1f} n {b:+.0f} (worst residual "
        f"{100 * cost['fd_line_residual']:.2f} %); log-log exponent {cost['fd_exponent']:.3f} "
        "(target: linear)"
    )
    with tempfile.TemporaryDirectory(prefix="symtdc-bench-") as cache:
        p = panda_loop(cache)
    out["panda"] = p
    print(
        f"Panda fd: {p['fd_instructions']} SX instructions, {p['fd_arithmetic']} arithmetic "
        f"(target <= 2500)"
    )
    print(
        f"Panda closed-loop step (velocity-free, RK4 x 4): {p['step_instructions']} "
        f"instructions, built in {p['build_s']:.2f} s, compiled in {p['compile_s']:.2f} s "
        "(target <= 10 s)"
    )
    print(
        f"compiled 10 s run: {p['run_10s_s']:.3f} s; {p['fd_evaluations']} pin.aba calls "
        f"from Python: {p['pin_aba_python_loop_s']:.3f} s; ratio {p['ratio']:.3f} "
        "(target <= 0.25)"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
