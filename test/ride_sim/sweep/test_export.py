"""sweep export: a result as an xarray Dataset (axes, conditions, realisations) and netCDF."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main
from ride_sim.sweep.export import to_dataset
from ride_sim.sweep.report import load_designs

BASE = (
    "base: {model: quarter_car_2dof, road: iso8608_C, controller: passive, duration_s: 1.0, "
    "rate_hz: 500, "
    "settle_s: 0.2}"
)
GRID = f"""
name: grid
{BASE}
conditions: {{road: {{C: 0.7, D: 0.3}}, speed_m_s: [10, 20], realisations: 3}}
axes:
  links.suspension.damping_n_s_m: {{min: 300, max: 2400, count: 3, scale: log}}
  bodies.body.mass_kg: [300, 450]
"""


@pytest.fixture(scope="module")
def grid_result(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("export")
    spec = tmp / "g.yaml"
    spec.write_text(GRID)
    out = tmp / "g.parquet"
    assert main(["sweep", "run", str(spec), "--out", str(out), "--serial", "--quiet"]) == 0
    return out


def test_a_grid_has_its_axes_conditions_and_realisations_as_dimensions(grid_result):
    ds = to_dataset(grid_result)
    assert dict(ds.sizes) == {
        "links.suspension.damping_n_s_m": 3,
        "bodies.body.mass_kg": 2,
        "condition": 4,
        "realisation": 3,
    }
    assert list(ds["bodies.body.mass_kg"].values) == [300.0, 450.0]
    assert list(ds.road.values) == ["iso8608_C", "iso8608_C", "iso8608_D", "iso8608_D"]
    assert list(ds.speed_m_s.values) == [10.0, 20.0, 10.0, 20.0]
    assert ds.weight.values == pytest.approx([0.35, 0.35, 0.15, 0.15])
    assert list(ds.road_seed.values) == [1, 2, 3]
    # every row is at its place: the cell of its design, condition and realisation holds its values
    rows = pq.read_table(grid_result).to_pylist()
    assert len(rows) == 3 * 2 * 4 * 3
    for r in rows:
        cell = ds.sel(
            {
                "links.suspension.damping_n_s_m": r["links.suspension.damping_n_s_m"],
                "bodies.body.mass_kg": r["bodies.body.mass_kg"],
            }
        ).isel(condition=r["condition"], realisation=r["realisation"])
        assert int(cell.case_id) == r["case_id"]
        assert float(cell.head_a_w_m_s2) == r["head_a_w_m_s2"]
        assert float(cell["seg.wheel.vdv_m_s1_75"]) == r["seg.wheel.vdv_m_s1_75"]
        assert str(cell.status.values) == "ok"
    # the aggregate variable is the report's, and xarray's own weighted mean gives it too
    by_hand = ds.head_a_w_m_s2.mean("realisation").weighted(ds.weight).sum("condition")
    np.testing.assert_allclose(ds["aggregate.head_a_w_m_s2"].values, by_hand.values, rtol=1e-12)
    _, _, axes, _, d = load_designs(grid_result)
    for i in range(d.n):
        at = ds["aggregate.tyre_load_ratio_rms"].sel({a: d.values[a][i] for a in axes})
        assert float(at) == pytest.approx(d.metrics["tyre_load_ratio_rms"][i], rel=1e-12)


def test_netcdf_round_trip_and_the_command(grid_result, tmp_path, capsys):
    import xarray as xr

    out = tmp_path / "g.nc"
    assert main(["sweep", "export", str(grid_result), "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert (
        "dimensions links.suspension.damping_n_s_m 3, bodies.body.mass_kg 2, condition 4, "
        "realisation 3"
        in line
    )
    with xr.open_dataset(out) as back:
        ds = to_dataset(grid_result)
        for name in ("head_a_w_m_s2", "aggregate.head_a_w_m_s2", "tyre.tyre.load_ratio_rms"):
            np.testing.assert_array_equal(back[name].values, ds[name].values)
        assert list(back.road.values) == list(ds.road.values)
        assert (back.case_id.values == ds.case_id.values).all()
        assert back.attrs["ride_sim.sweep"] == ds.attrs["ride_sim.sweep"]
    assert (
        main(["sweep", "export", str(grid_result), "--out", str(out)]) == 2
    )  # exists: no --overwrite
    assert "exists" in capsys.readouterr().err
    assert main(["sweep", "export", str(grid_result), "--out", str(out), "--overwrite"]) == 0


def test_sampled_designs_and_optimisation_trials_are_a_design_dimension(tmp_path):
    spec = tmp_path / "o.yaml"
    spec.write_text(
        f"name: o\n{BASE}\nconditions: {{road: [C, D], realisations: 2}}\n"
        "sampling: {method: lhs, samples: 3}\naxes:\n"
        "  links.suspension.damping_n_s_m: {min: 300, max: 2400}\n"
        "  bodies.body.mass_kg: [300, 450]\n"
        "optimise: {trials: 4, batch: 2}\n"
    )
    lhs, opt = tmp_path / "l.parquet", tmp_path / "t.parquet"
    assert main(["sweep", "run", str(spec), "--out", str(lhs), "--serial", "--quiet"]) == 0
    assert main(["sweep", "optimise", str(spec), "--out", str(opt), "--serial", "--quiet"]) == 0
    a = to_dataset(lhs)
    assert dict(a.sizes) == {"design": 6, "condition": 2, "realisation": 2}
    assert a["bodies.body.mass_kg"].dims == ("design",)
    t = to_dataset(opt)
    assert dict(t.sizes) == {"design": 4, "condition": 2, "realisation": 2}
    assert list(t.trial.values) == [0, 1, 2, 3] and list(t.trial_state.values) == ["COMPLETE"] * 4
    rows = pq.read_table(opt).to_pylist()
    for r in rows:
        cell = t.isel(design=r["trial"], condition=r["condition"], realisation=r["realisation"])
        assert float(cell.head_a_w_m_s2) == r["head_a_w_m_s2"]
        assert float(cell["links.suspension.damping_n_s_m"]) == r["links.suspension.damping_n_s_m"]
    assert main(["sweep", "export", str(opt), "--out", str(tmp_path / "t.nc")]) == 0


@pytest.mark.parametrize(
    "make, out, words",
    [
        (lambda p: p.write_text("not parquet"), "x.nc", "not a readable Parquet file"),
        (None, "x.csv", "--out"),
        (
            lambda p: __import__("pyarrow.parquet").parquet.write_table(
                __import__("pyarrow").table({"a": [1]}), p
            ),
            "x.nc",
            "not a ride-sim sweep result",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(
    make, out, words, tmp_path, capsys, grid_result
):
    result = tmp_path / "r.parquet"
    if make is None:
        result = grid_result
    else:
        make(result)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["sweep", "export", str(result), "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
