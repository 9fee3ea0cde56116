"""Shared fixtures: headless matplotlib, figure cleanup, and the toolchain policy.

Toolchain tests (marker ``toolchain``) skip with a stated reason when gcc is missing on a
developer machine; under CI (``CI`` set) a missing toolchain is a failure, never a skip.
"""

from __future__ import annotations

import os
import shutil

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

from symtdc.models import build_model
from symtdc.params import ArmParams


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture
def gcc() -> str:
    """Path of gcc, for tests that compile; never skipped silently."""
    path = shutil.which("gcc")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("gcc is required in CI (toolchain test) but was not found on PATH")
        pytest.skip("toolchain test: gcc not found on PATH (install gcc to run it)")
    return path


@pytest.fixture(scope="session")
def printed():
    return build_model("printed")


@pytest.fixture(scope="session")
def lagrange2():
    return build_model("lagrange", 2)


@pytest.fixture(scope="session")
def paper_arm() -> ArmParams:
    return ArmParams.paper()


_DESELECTED: list[int] = []  # this process's deselections; each xdist worker's, on the controller


def pytest_deselected(items):
    _DESELECTED.append(len(items))


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """xdist: a worker's deselections reach the controller (every worker collects all)."""
    _WORKERS.append(getattr(node, "workeroutput", {}).get("deselected", 0))


_WORKERS: list[int] = []


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Name what the marker expression left out, so no test is deselected silently."""
    count = max([sum(_DESELECTED), *_WORKERS])
    if count:
        expr = config.getoption("markexpr") or ""
        terminalreporter.write_line(
            f"{count} test(s) deselected (-m {expr!r}"
            + (", -k" if config.getoption("keyword") else "")
            + "): the slow ones run with `pytest -m slow`; CI runs both passes (.ci/run)",
            yellow=True,
        )


def pytest_sessionfinish(session, exitstatus):
    """Under CI nothing may be skipped: turn any skip into a failing exit status."""
    if hasattr(session.config, "workeroutput"):  # an xdist worker: report to the controller
        session.config.workeroutput["deselected"] = sum(_DESELECTED)
    if not os.environ.get("CI"):
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter else []
    if skipped:
        reporter.write_line(
            f"CI: {len(skipped)} test(s) skipped; nothing may be skipped in CI", red=True
        )
        session.exitstatus = 1
