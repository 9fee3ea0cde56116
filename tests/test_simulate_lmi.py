"""symtdc simulate --observer-gains FILE and --require-lmi, wired to lmi/."""

from __future__ import annotations

import json

from symtdc.cli.main import main
from symtdc.experiment import Experiment


def test_designed_gains_pass_require_lmi_and_run(tmp_path, capsys):
    gains = tmp_path / "g.json"
    assert main(["lmi", "design", "--T", "10,10", "--eta-min", "0.01", "--json", str(gains)]) == 0
    designed = json.loads(gains.read_text())["gains"]
    capsys.readouterr()
    args = ["simulate", "--controller", "velocity-free", "--time", "0.2", "--quiet"]
    assert main([*args, "--observer-gains", str(gains), "--require-lmi"]) == 0
    # the file's gains are the ones that ran
    res = Experiment.from_fields(
        controller="velocity-free", time=0.1, observer_gains=str(gains)
    ).resolve()
    assert list(res.gains.observer.L1) == designed["L1"]  # type: ignore[attr-defined]


def test_require_lmi_refuses_the_papers_gains_with_the_failing_condition(capsys):
    args = ["simulate", "--controller", "velocity-free", "--time", "0.2", "--quiet"]
    assert main([*args, "--require-lmi"]) == 3
    assert "condition 3" in capsys.readouterr().err


def test_observer_gain_options_need_the_observer(tmp_path, capsys):
    from symtdc.controllers import ObserverGains

    f = tmp_path / "g.json"  # an older 'lmi design --json' report: observer gains only
    f.write_text(json.dumps({"gains": ObserverGains.default(2).as_dict()}))
    assert main(["simulate", "--controller", "tdc", "--observer-gains", str(f), "--quiet"]) == 2
    assert "needs the observer" in capsys.readouterr().err
    assert main(["simulate", "--controller", "tdc", "--require-lmi", "--quiet"]) == 2
    assert "no observer" in capsys.readouterr().err


def test_require_lmi_solver_failure_is_one_line_and_exit_1(monkeypatch, capsys):
    """A solve that fails decides nothing: one line, exit 1, no run (as lmi check)."""
    import symtdc.lmi.run_check as run_check
    from symtdc.lmi.errors import SolverError

    def fail(*_a, **_k):  # type: ignore[no-untyped-def]
        raise SolverError("sampled-data: max margin: solver CLARABEL failed", "CLARABEL")

    monkeypatch.setattr(run_check, "check_lemma1", fail)
    args = ["simulate", "--controller", "velocity-free", "--time", "0.2", "--quiet"]
    assert main([*args, "--require-lmi"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("symtdc: solver failure:") and "Traceback" not in err
