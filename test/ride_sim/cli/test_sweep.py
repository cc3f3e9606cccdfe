"""The command-line side of ``ride-sim sweep report --verify``: its ROS domain follows the rule of
run and play. The report and the verification are replaced (no sweep, no node)."""

from __future__ import annotations

import pytest

import ride_sim.cosim as cosim
import ride_sim.sweep.report as sweep_report
import ride_sim.sweep.verify as sweep_verify
from ride_sim.cli import main


@pytest.mark.parametrize("argv, env, expected", [([], None, None), ([], "9", 9), (["--domain-id", "5"], "9", 5)])
def test_verify_runs_in_the_domain_of_the_rule(capsys, monkeypatch, tmp_path, argv, env, expected):
    seen = []
    monkeypatch.setattr(sweep_report, "write_report", lambda *a, **kw: {"limits": {}, "designs": 1, "pareto": 1,
                                                                         "within_limits": 1})
    monkeypatch.setattr(cosim, "run", lambda config, bag, **kw: seen.append(kw.get("domain_id")))

    def fake_verify(result, k, run_cosim, work):
        run_cosim("config", work / "bag", progress=False)  # as verify_case calls it
        return [{"case_id": 0, "ok": True, "max_difference": 0.0, "message": "", "bag": work / "bag"}]

    monkeypatch.setattr(sweep_verify, "verify", fake_verify)
    if env is None:
        monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    else:
        monkeypatch.setenv("ROS_DOMAIN_ID", env)
    result = tmp_path / "r.parquet"
    result.write_bytes(b"")
    assert main(["sweep", "report", str(result), "--out", str(tmp_path / "o"), "--verify", "1", *argv]) == 0
    assert seen == [expected]
    assert ("verify: ROS domain" in capsys.readouterr().out) == (expected is not None)
