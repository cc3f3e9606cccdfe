"""``ride-sim analyse`` on the folder of a ``run --compare``: the bags in it, in the order recorded."""

from __future__ import annotations

import os

from ride_sim.cli import main
from ride_sim.app.offline_bag import write_offline_bag
from ride_sim.core.runconfig import RunConfig


def test_the_folder_of_a_compare_run_stands_for_its_bags(capsys, tmp_path):
    root = tmp_path / "default"
    for i, name in enumerate(("skyhook", "passive")):  # recorded skyhook first: the name order is not the order
        write_offline_bag(RunConfig(model="quarter_car_2dof", road="seed_sine_bump", controller=name,
                                    duration_s=0.5), root / name)
        os.utime(root / name / "metadata.yaml", (1_000_000 + i, 1_000_000 + i))
    (root / "comfort.png").write_bytes(b"not a bag")  # what run --compare writes beside the bags
    assert main(["analyse", str(root)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"analyse: {root} holds 2 bags: skyhook, passive (in the order recorded")
    # the first recorded is the reference, in the report's summary and in its tables
    assert f"- reference: skyhook: 500 samples (0.5 s), bag {root / 'skyhook'}" in captured.out
    assert captured.out.index(f"bag {root / 'skyhook'}") < captured.out.index(f"bag {root / 'passive'}")
    assert "skyhook (without)" in captured.out


def test_a_folder_without_bags_is_still_not_a_bag(capsys, tmp_path):
    (tmp_path / "empty").mkdir()
    assert main(["analyse", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a rosbag2 bag" in err
