"""ride_sim.wire.arbitration: whose commands and road samples the plant loop takes (no ROS)."""

from __future__ import annotations

import pytest

from ride_sim.core.model import load_model
from ride_sim.core.plant import Plant
from ride_sim.core.plant_loop import PlantLoop
from ride_sim.wire.arbitration import REFUSAL_LOG_S, SOURCE_SILENT_S, SourceArbiter

CONTROLLER = b"c" * 16
SECOND = b"s" * 16
ROGUE = b"r" * 16
ROAD = b"o" * 16


class Names:
    """A stand-in for PublisherNames: a fixed graph (publisher GID -> node), minus ``gone``."""

    def __init__(self, nodes: dict[bytes, str], allowed_node: str | None):
        self.nodes = nodes
        self.allowed_node = allowed_node
        self.gone: set[bytes] = set()
        self.asked_again = 0

    def name(self, gid):
        return self.nodes.get(gid, f"an unknown node (gid {gid.hex()})")

    def resolve(self, gid):
        return self.name(gid)

    def allowed(self, gid):
        return self.allowed_node is None or gid is None or self.name(gid) == self.allowed_node

    def present(self, gid, now):
        return gid not in self.gone

    def ask_again(self):
        self.asked_again += 1


@pytest.fixture()
def setup():
    model = load_model("quarter_car_2dof")
    loop = PlantLoop(model, Plant(model, 1000.0), n_steps=100)
    names = Names(
        {CONTROLLER: "/controller", SECOND: "/controller", ROGUE: "/rogue", ROAD: "/road"},
        "/controller",
    )
    loop.on_road(0, ["wheel"], [0.0], [0.0], source=ROAD)
    loop.step(0.0)  # measurement 0 is out
    return loop, names, SourceArbiter(names, loop, command_node="/controller", road_node="/road")


def command(arbiter, source, answered=0):
    return arbiter.take_command(answered, ["suspension"], [1.0], 0.0, token=None, source=source)


def kinds(loop):
    return [f.kind for f in loop.counters.faults]


def test_the_first_valid_command_of_the_named_node_takes_the_source_and_is_recorded(setup):
    loop, _, arbiter = setup
    assert not command(arbiter, ROGUE)  # another node: rejected, named, never the source
    assert loop.commands.source is None
    assert command(arbiter, CONTROLLER)
    assert loop.commands.source == CONTROLLER and arbiter.command_source_name == "/controller"
    assert kinds(loop) == ["command_rejected", "second_command_publisher", "command_source"]
    assert "/rogue also publishes commands" in loop.counters.faults[1].detail
    assert CONTROLLER.hex() in loop.counters.faults[-1].detail


def test_a_second_publisher_is_named_once_and_its_commands_rejected(setup):
    loop, _, arbiter = setup
    assert command(arbiter, CONTROLLER)
    assert not command(arbiter, SECOND) and not command(arbiter, SECOND)
    assert kinds(loop).count("second_command_publisher") == 1
    assert loop.counters.rejected_by_reason == {"source": 2}


def test_when_the_source_leaves_the_next_valid_publisher_takes_over(setup):
    loop, names, arbiter = setup
    assert command(arbiter, CONTROLLER)
    names.gone.add(CONTROLLER)
    loop.on_road(1, ["wheel"], [0.0], [0.0], source=ROAD)
    loop.step(0.001)
    assert command(arbiter, SECOND, answered=1)
    assert loop.commands.source == SECOND
    assert "command_source_lost" in kinds(loop) and kinds(loop)[-1] == "command_source"


def test_without_a_node_name_anyone_may_be_the_source_and_without_info_it_is_unknown(setup):
    loop, names, _ = setup
    names.allowed_node = None
    arbiter = SourceArbiter(names, loop, command_node=None, road_node=None)
    assert command(arbiter, None) and arbiter.command_source_name == "unknown"


def test_road_samples_are_taken_only_from_the_named_road_node(setup):
    _, names, arbiter = setup
    assert arbiter.road_allowed(ROAD) == (True, None)
    assert arbiter.road_allowed(None) == (True, None)  # no MessageInfo
    assert arbiter.road_allowed(ROGUE) == (False, "/rogue")
    anyone = SourceArbiter(names, arbiter.loop, command_node="/controller", road_node=None)
    assert anyone.road_allowed(ROGUE) == (True, None)


def test_the_final_source_name_is_asked_of_the_graph_again(setup):
    _, names, arbiter = setup
    assert arbiter.final_source_name() is None and names.asked_again == 0
    command(arbiter, CONTROLLER)
    names.nodes[CONTROLLER] = "/renamed"
    assert arbiter.final_source_name() == "/renamed" and names.asked_again == 1


def at(arbiter, source, now, answered=0, token=None):
    return arbiter.take_command(answered, ["suspension"], [1.0], now, token=token, source=source)


def test_a_silent_source_is_replaced_by_the_restarted_publisher_of_its_node(setup):
    # a controller killed and started again: its old publisher stays in the graph (the names
    # stand-in never drops it) but sends nothing; the new one, of the same node, takes over
    loop, _, arbiter = setup
    assert at(arbiter, CONTROLLER, 10.0)
    early = SOURCE_SILENT_S / 2
    assert not at(arbiter, SECOND, 10.0 + early)  # the source may only be slow: still rejected
    second = [f.detail for f in loop.counters.faults if f.kind == "second_command_publisher"]
    assert len(second) == 1 and "a second publisher of /controller" in second[0]
    assert SECOND.hex() in second[0] and CONTROLLER.hex() in second[0]
    assert at(arbiter, SECOND, 10.0 + SOURCE_SILENT_S)
    assert loop.commands.source == SECOND
    assert kinds(loop)[-2:] == ["command_source_lost", "command_source"]
    lost, taken = loop.counters.faults[-2].detail, loop.counters.faults[-1].detail
    assert CONTROLLER.hex() in lost and "has sent no command for" in lost
    assert SECOND.hex() in taken and f"{SOURCE_SILENT_S / 2:.3f} s after its first command" in taken
    assert not at(arbiter, CONTROLLER, 10.0 + SOURCE_SILENT_S + 0.01)  # old, if live


def test_a_live_source_keeps_its_place_however_long_a_second_publisher_sends(setup):
    loop, _, arbiter = setup
    step = SOURCE_SILENT_S * 0.9
    for i in range(20):
        assert at(arbiter, CONTROLLER, i * step)
        assert not at(arbiter, SECOND, i * step + step / 2)
    assert loop.commands.source == CONTROLLER and "command_source_lost" not in kinds(loop)
    assert loop.counters.rejected_by_reason == {"source": 20}


def test_a_publisher_that_may_not_command_never_unlocks_a_silent_source(setup):
    loop, _, arbiter = setup
    assert at(arbiter, CONTROLLER, 0.0)
    assert not at(arbiter, ROGUE, 100 * SOURCE_SILENT_S)
    assert loop.commands.source == CONTROLLER and "command_source_lost" not in kinds(loop)


def test_refusals_for_token_and_stamp_are_logged_at_once_then_rate_limited():
    model = load_model("quarter_car_2dof")
    loop = PlantLoop(model, Plant(model, 1000.0), n_steps=100, token="run")
    loop.on_road(0, ["wheel"], [0.0], [0.0], source=ROAD)
    loop.step(0.0)
    lines = []
    names = Names({CONTROLLER: "/outsider", ROAD: "/road"}, None)
    arbiter = SourceArbiter(names, loop, command_node=None, road_node=None, log=lines.append)
    # 1,000 commands a second without the token, for twice the log period
    n = int(2 * REFUSAL_LOG_S * 1000)
    for i in range(n):
        assert not at(arbiter, CONTROLLER, i / 1000, token="")
    assert loop.counters.rejected_by_reason == {"token": n}
    assert 2 <= len(lines) <= 3  # the first at once, then one a period
    fix = "copy the measurement's header (stamp and frame_id) into the command"
    assert "/outsider" in lines[0] and "(token)" in lines[0] and fix in lines[0]
    assert "1 refused for this reason so far" in lines[0]
    assert f"{int(REFUSAL_LOG_S * 1000)} since the last line" in lines[1]
    assert not at(arbiter, CONTROLLER, n / 1000, answered=7, token="run")  # a future stamp
    assert "(stamp)" in lines[-1] and fix in lines[-1]  # another reason: at once too
    assert at(arbiter, CONTROLLER, n / 1000, token="run")
    assert len([ln for ln in lines if "(stamp)" in ln]) == 1
