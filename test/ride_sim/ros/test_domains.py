"""The domain rule shared by ``ride-sim run``, ``play`` and ``sweep report --verify``
(ride_sim.ros.domains.choose_domain)."""

from __future__ import annotations

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import choose_domain


@pytest.mark.parametrize("given, env, default, expected", [
    (7, {"ROS_DOMAIN_ID": "12"}, None, (7, "--domain-id")),      # the option wins over the environment
    (0, {}, None, (0, "--domain-id")),                             # 0 is a domain, not "not given"
    (None, {"ROS_DOMAIN_ID": "12"}, None, (12, "ROS_DOMAIN_ID")),  # run: the exported domain
    (None, {"ROS_DOMAIN_ID": "12"}, 0, (12, "ROS_DOMAIN_ID")),     # play: the same
    (None, {"ROS_DOMAIN_ID": " 3 "}, 0, (3, "ROS_DOMAIN_ID")),
    (None, {}, None, (None, "free")),                              # run: a free isolated one
    (None, {"ROS_DOMAIN_ID": ""}, None, (None, "free")),           # set but empty: not set
    (None, {}, 0, (0, "default")),                                 # play: 0
])
def test_the_rule(given, env, default, expected):
    choice = choose_domain(given, default=default, environ=env)
    assert (choice.domain_id, choice.source) == expected
    text = choice.describe()
    assert (str(choice.domain_id) in text) if choice.domain_id is not None else ("free" in text)


def test_the_environment_is_read_when_none_is_given(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "44")
    assert choose_domain(None, default=None).domain_id == 44
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert choose_domain(None, default=None).domain_id is None


@pytest.mark.parametrize("given, env, key", [
    (300, {}, "--domain-id"), (-1, {}, "--domain-id"),
    (None, {"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID"), (None, {"ROS_DOMAIN_ID": "233"}, "ROS_DOMAIN_ID"),
    (None, {"ROS_DOMAIN_ID": "-4"}, "ROS_DOMAIN_ID"),
])
def test_bad_domains_name_where_they_came_from(given, env, key):
    with pytest.raises(ConfigError) as info:
        choose_domain(given, default=0, environ=env)
    assert info.value.key == key and "0..232" in str(info.value)
