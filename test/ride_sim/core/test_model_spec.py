"""ride_sim.core.model_spec: a model's files read and merged without assembling it, and what model list shows."""

from __future__ import annotations

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import load_model, shipped_models
from ride_sim.core.model_spec import ModelSummary, summarise


def write(tmp_path, name, text):
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", shipped_models())
def test_the_summary_of_every_shipped_model_is_what_its_assembled_model_says(name):
    model = load_model(name)
    assert summarise(name) == ModelSummary(model.name, model.description, model.n_dof)


def test_rotations_of_bodies_in_parts_count_and_the_including_file_names_the_model(tmp_path):
    write(tmp_path, "parts/car.yaml", "name: part\ndescription: a part\n"
          "bodies:\n  body: {mass_kg: 1000, pitch_inertia_kg_m2: 1500, roll_inertia_kg_m2: 400}\n"
          "  wheel: {mass_kg: 40, group: wheel}\n"
          "contacts: {fl: {x_m: 1.0, y_m: 0.7}, fr: {x_m: 1.0, y_m: -0.7}, r: {x_m: -1.0}}\n"
          "links:\n"
          "  fl: {lower: road.fl, upper: {body: body, x_m: 1.0, y_m: 0.7}, stiffness_n_m: 2.0e5, damping_n_s_m: 0, kind: tyre}\n"
          "  fr: {lower: road.fr, upper: {body: body, x_m: 1.0, y_m: -0.7}, stiffness_n_m: 2.0e5, damping_n_s_m: 0, kind: tyre}\n"
          "  r: {lower: road.r, upper: wheel, stiffness_n_m: 2.0e5, damping_n_s_m: 0, kind: tyre}\n"
          "  spring: {lower: wheel, upper: {body: body, x_m: -1.0}, stiffness_n_m: 2.0e4, damping_n_s_m: 1500}\n")
    write(tmp_path, "parts/seat.yaml", "bodies:\n  seat: {mass_kg: 10, group: seat}\n"
          "links:\n  seat: {lower: {body: body, x_m: 0.2}, upper: seat, stiffness_n_m: 5.0e4, damping_n_s_m: 300}\n")
    top = write(tmp_path, "car.yaml", "description: body that pitches and rolls\ninclude: [parts/car.yaml, parts/seat.yaml]\n")
    model = load_model(str(top))
    assert model.n_dof == 5  # body z, pitch, roll; wheel z; seat z
    assert summarise(str(top)) == ModelSummary("car", "body that pitches and rolls", 5) \
        == ModelSummary(model.name, model.description, model.n_dof)


@pytest.mark.parametrize("text, words", [("name: x\nbodies: [1, 2]\n", "bodies"),
                                         ("bodies:\n  w: 3\n", "bodies.w"),
                                         ("description: 7\nbodies:\n  w: {mass_kg: 1}\n", "description"),
                                         ("include: [nothing.yaml]\n", "included part 'nothing.yaml' not found")])
def test_a_description_the_summary_cannot_read_is_one_line_naming_it(tmp_path, text, words):
    path = write(tmp_path, "m.yaml", text)
    with pytest.raises(ConfigError) as err:
        summarise(str(path))
    assert str(path) in str(err.value) and words in str(err.value) and "\n" not in str(err.value)


def test_an_unknown_name_is_refused_as_load_model_refuses_it():
    with pytest.raises(ConfigError) as summary_error:
        summarise("quater_car")
    with pytest.raises(ConfigError) as model_error:
        load_model("quater_car")
    assert str(summary_error.value) == str(model_error.value)


SEAT_PART = "bodies:\n  seat: {mass_kg: 10, group: seat}\n" \
            "links:\n  seat: {lower: wheel, upper: seat, stiffness_n_m: 5.0e4, damping_n_s_m: 300}\n"


def three_part_model(tmp_path):
    """wheel (its own), seat (a part), head (a part that includes the neck link)"""
    write(tmp_path, "parts/seat.yaml", SEAT_PART)
    write(tmp_path, "parts/human.yaml", "include: [neck.yaml]\nbodies:\n  head: {mass_kg: 5, group: human}\n")
    write(tmp_path, "parts/neck.yaml", "links:\n  neck: {lower: seat, upper: head, stiffness_n_m: 1.0e5, damping_n_s_m: 100}\n")
    return write(tmp_path, "m.yaml", "include: [parts/human.yaml, parts/seat.yaml]\ncontacts: {c: {}}\n"
                 "bodies:\n  wheel: {mass_kg: 40}\n"
                 "links:\n  tyre: {lower: road.c, upper: wheel, stiffness_n_m: 2.0e5, damping_n_s_m: 0, kind: tyre}\n")


def masses(model):
    return {b.name: b.mass_kg for b in model.bodies}


def test_a_part_is_read_again_once_it_is_edited(tmp_path):
    top = three_part_model(tmp_path)
    assert summarise(str(top)).n_dof == 3 and masses(load_model(str(top)))["seat"] == 10
    write(tmp_path, "parts/seat.yaml", SEAT_PART.replace("mass_kg: 10,", "mass_kg: 12,").replace(
        "links:\n", "  cushion: {mass_kg: 2, group: seat}\nlinks:\n  cushion: {lower: seat, upper: cushion, "
        "stiffness_n_m: 1.0e5, damping_n_s_m: 100}\n"))
    assert summarise(str(top)).n_dof == 4
    assert masses(load_model(str(top))) == {"seat": 12.0, "cushion": 2.0, "head": 5.0, "wheel": 40.0}


def test_what_one_model_does_with_its_description_leaves_the_next_read_of_its_parts_alone(tmp_path):
    top = three_part_model(tmp_path)
    first = load_model(str(top))
    first.spec["bodies"]["head"]["mass_kg"] = 99.0  # a caller changing what it was given
    first.spec["bodies"]["seat"]["mass_kg"] = 99.0
    first.spec["links"].pop("neck")
    for _ in range(2):
        again = load_model(str(top))
        assert masses(again) == {"seat": 10.0, "head": 5.0, "wheel": 40.0}
        assert sorted(link.name for link in again.links) == ["neck", "seat", "tyre"]
