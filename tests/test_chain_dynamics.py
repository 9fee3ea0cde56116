"""Forward dynamics of the planar arm, both algorithms (the dense LDL^T of M_phi and the
O(n) recursion of symtdc.models.chain), against numpy: ddq = M^-1 (tau - C dq - G) with
M from link Jacobians and the bias from the centres-of-mass accelerations."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from symtdc.models import build_model, ldl_solve
from symtdc.models.base import symbols
from symtdc.models.chain import chain_forward_dynamics, chain_parameters
from symtdc.models.lagrange import RECURSION_LINKS, _trig
from symtdc.params import ArmParams

import reference_dynamics as ref

EPS = np.finfo(float).eps


def _recursion(n: int) -> ca.Function:
    """chain_forward_dynamics on its own, for any n (the model uses it from
    RECURSION_LINKS links), without friction: Q = tau."""
    q, dq, theta, p = symbols(n)
    tau = ca.SX.sym("tau", n)
    beta, w = chain_parameters(p["m"], p["l"], p["lc"])
    c, s = _trig(q)
    d = [w[a] + p["I"][a] for a in range(n)]
    cphi, sphi = [c[a, -1] for a in range(n)], [s[a, -1] for a in range(n)]
    ddq = chain_forward_dynamics(cphi, sphi, dq, tau, p["l"], beta, d, p["g"])
    return ca.Function("chain_fd", [q, dq, tau, theta], [ddq])


def _random_arm(rng: np.random.Generator, n: int) -> ArmParams:
    # lc up to l and beyond the default point masses, link inertias, no friction
    return ArmParams(
        m=rng.uniform(0.2, 2, n),
        l=rng.uniform(0.3, 1.2, n),
        lc=rng.uniform(0.1, 1.2, n),
        I=rng.uniform(0, 0.1, n),
        g=9.81,
        Fc=np.zeros(n),
        Fv=np.zeros(n),
    )


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 12])
def test_recursion_and_model_fd_match_numpy(n):
    rng = np.random.default_rng(100 + n)
    chain, model = _recursion(n), build_model("lagrange", n)
    for _ in range(12):
        p = _random_arm(rng, n)
        q, dq = rng.uniform(-np.pi, np.pi, n), rng.uniform(-10, 10, n)
        tau = rng.uniform(-20, 20, n)
        M, _ = ref.n_link_M_G(q, p.m, p.l, p.lc, p.I, p.g)
        want = np.linalg.solve(M, tau - ref.n_link_bias(q, dq, p.m, p.l, p.lc, p.g))
        # both solves are backward stable, so their forward error is a small multiple of
        # eps cond(M) |ddq|; the sides also sum M and the bias in different orders.
        # Observed at most 6.2 eps cond(M) |ddq| (n = 1..12); 100 leaves margin, and a
        # wrong term is off by O(1), far above it (cond(M) <= ~1.5e3 here: <= 3.3e-11)
        tol = 100 * EPS * np.linalg.cond(M) * np.abs(want).max()
        for fd in (chain, model.fd):
            got = np.asarray(fd(q, dq, tau, p.pack())).ravel()
            assert np.abs(got - want).max() <= tol, (fd.name(), n, got, want)


def test_model_uses_the_recursion_from_recursion_links():
    # the dense LDL^T grows as n^3 (fd at 12 links was 2.6x its size at 8); the
    # recursion as n (about 100 instructions per link with the parameter terms)
    size = {n: build_model("lagrange", n).fd.n_instructions() for n in (7, 8, 12)}
    assert RECURSION_LINKS == 8
    assert size[12] < 1.7 * size[8]
    assert size[8] - size[7] < 0.2 * size[7]  # no cubic step at the switch


@pytest.mark.parametrize("n", [1, 2, 5, 8])
def test_ldl_solve_divides_once_per_pivot(n):
    # -1/D_j stays one division and each use of it a product (CasADi would turn
    # x * (1/D) back into x / D): n divisions, not n (n + 1) / 2
    A, b = ca.SX.sym("A", n, n), ca.SX.sym("b", n)
    f = ca.Function("s", [A, b], [ldl_solve(A, b)])
    ops = [f.instruction_id(k) for k in range(f.n_instructions())]
    assert ops.count(ca.OP_DIV) == n
