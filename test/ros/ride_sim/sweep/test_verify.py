"""sweep report --verify: the best cases through the real ROS co-simulation equal the sweep's rows."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main

pytestmark = pytest.mark.ros


def test_verify_reruns_the_best_cases_through_the_cosimulation(tmp_path, capsys):
    sweep = tmp_path / "s.yaml"
    # a gain axis (a controller file is written for the run), a model axis (model_set), conditions whose first
    # (the verified case's) is not the base's road and speed, and a start-up window (the row's settle_s)
    sweep.write_text("name: verify\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, "
                     "duration_s: 0.5, rate_hz: 500, speed_m_s: 20, settle_s: 0.2}\n"
                     "conditions: {road: [D, C], speed_m_s: [15], realisations: 2}\naxes:\n"
                     "  controller.damping_n_s_m: [900, 3100]\n  links.suspension.damping_n_s_m: [400.5]\n")
    result, out = tmp_path / "r.parquet", tmp_path / "rep"
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["sweep", "report", str(result), "--out", str(out), "--envelope", "0", "--verify", "2"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("verify case")]
    table = pq.read_table(result).to_pylist()
    # the best designs (mean head a_w over their roads), not the luckiest cases; of each its first case
    designs: dict[float, list[dict]] = {}
    for r in table:
        designs.setdefault(r["controller.damping_n_s_m"], []).append(r)
    ranked = sorted(designs.values(), key=lambda rows: sum(r["head_a_w_m_s2"] for r in rows) / len(rows))
    best = [min(rows, key=lambda r: r["case_id"]) for rows in ranked]
    assert [int(ln.split()[2].rstrip(":")) for ln in lines] == [r["case_id"] for r in best]
    assert all(": equal," in ln for ln in lines), lines
    assert all(f"bag {out / 'verify'}" in ln for ln in lines) and (out / "verify").is_dir()
    assert best[0]["engine"] == "batch"  # the sweep's vectorised engine against the ROS nodes
    assert (best[0]["road"], best[0]["speed_m_s"], best[0]["settle_s"]) == ("iso8608_D", 15.0, 0.2)


def test_verify_runs_in_the_domain_given(tmp_path, capsys, monkeypatch):
    """--domain-id, else ROS_DOMAIN_ID, reaches the co-simulation; a bad one is refused before any work."""
    from ride_sim.app import cosim

    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: verify\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: passive, "
                     "duration_s: 0.2, rate_hz: 500, speed_m_s: 20, settle_s: 0.1}\naxes:\n  speed_m_s: [10, 20]\n")
    result = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    seen = []

    class Incomplete:
        complete, problems, bag = False, ["stand-in"], None

    def stand_in(config, bag, **kwargs):
        seen.append(kwargs.get("domain_id"))
        return Incomplete()

    monkeypatch.setattr(cosim, "run", stand_in)
    monkeypatch.setenv("ROS_DOMAIN_ID", "17")
    assert main(["sweep", "report", str(result), "--out", str(tmp_path / "a"), "--envelope", "0", "--verify", "1",
                 "--domain-id", "42"]) == 1
    assert main(["sweep", "report", str(result), "--out", str(tmp_path / "b"), "--envelope", "0", "--verify", "1"]) == 1
    assert seen == [42, 17]
    assert "verify: ROS domain 42" in capsys.readouterr().out  # (run's and play's rule and line: choose_domain)
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert main(["sweep", "report", str(result), "--out", str(tmp_path / "c"), "--envelope", "0", "--verify", "1"]) == 1
    assert seen == [42, 17, None]  # a free domain is reserved
    capsys.readouterr()
    for bad, env, words in ((["--domain-id", "300"], None, "--domain-id: must be a whole number in 0..232"),
                            ([], "x", "ROS_DOMAIN_ID: must be a whole number in 0..232")):
        if env is not None:
            monkeypatch.setenv("ROS_DOMAIN_ID", env)
        assert main(["sweep", "report", str(result), "--out", str(tmp_path / "d"), "--envelope", "0", "--verify", "1"]
                    + bad) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and words in err, err
        assert not (tmp_path / "d").exists() and len(seen) == 3


def test_verify_refuses_a_bad_count(tmp_path, capsys):
    assert main(["sweep", "report", str(tmp_path / "none.parquet"), "--out", str(tmp_path / "o"), "--verify", "0"]) == 2
    assert "--verify" in capsys.readouterr().err  # refused for the count, before the missing file
