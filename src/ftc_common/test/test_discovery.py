"""ftc_common.discovery: the environment that keeps a graph on this machine without shared memory."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from ftc_common import discovery

RANGE, PROFILE = discovery.RANGE_ENV, discovery.PROFILES_ENV


def ours() -> str:
    return str(discovery.loopback_profile())


def test_the_default_becomes_the_loopback_profile():
    for env in ({}, {RANGE: "LOCALHOST"}, {RANGE: "localhost"}, {RANGE: ""}):
        discovery.keep_local(env)
        assert env == {RANGE: "SYSTEM_DEFAULT", PROFILE: ours()}
        assert discovery.is_local(env)
        discovery.keep_local(env)                     # applied twice: the same
        assert env == {RANGE: "SYSTEM_DEFAULT", PROFILE: ours()}


def test_another_checkouts_profile_is_ours_and_repointed():
    for start in ("LOCALHOST", "SYSTEM_DEFAULT"):
        env = {RANGE: start, PROFILE: "/tmp/gone/src/ftc_common/config/fastdds_loopback.xml"}
        if start == "SYSTEM_DEFAULT":
            assert not discovery.is_local(env)        # a profile not on disk keeps nothing local
        discovery.keep_local(env)
        assert env == {RANGE: "SYSTEM_DEFAULT", PROFILE: ours()}


def test_a_wider_range_drops_the_stacks_profile():
    # after sourcing env.sh, `export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` must reach the network
    env = {RANGE: "SUBNET", PROFILE: ours()}
    discovery.keep_local(env)
    assert env == {RANGE: "SUBNET"}
    assert not discovery.is_local(env)
    plain = {RANGE: "SYSTEM_DEFAULT"}                 # Fast DDS's own defaults, asked for
    discovery.keep_local(plain)
    assert plain == {RANGE: "SYSTEM_DEFAULT"} and not discovery.is_local(plain)


def test_a_profile_of_ones_own_is_left_alone():
    for start in ({PROFILE: "/etc/my_fastdds.xml"},
                  {RANGE: "SUBNET", PROFILE: "/etc/my_fastdds.xml"}):
        env = dict(start)
        discovery.keep_local(env)
        assert env == start
    # SYSTEM_DEFAULT with another profile says nothing about where discovery reaches
    assert not discovery.is_local({RANGE: "SYSTEM_DEFAULT", PROFILE: "/etc/my_fastdds.xml"})
    assert discovery.is_local({RANGE: "LOCALHOST", PROFILE: "/etc/my_fastdds.xml"})


def test_force_local_overrides_a_wider_range():
    for start in ({RANGE: "SUBNET"}, {RANGE: "SUBNET", PROFILE: ours()}, {RANGE: "SYSTEM_DEFAULT"}):
        env = dict(start)
        discovery.force_local(env)
        assert env == {RANGE: "SYSTEM_DEFAULT", PROFILE: ours()}, start
    own = {RANGE: "SUBNET", PROFILE: "/etc/my_fastdds.xml"}
    discovery.force_local(own)
    assert own == {RANGE: "LOCALHOST", PROFILE: "/etc/my_fastdds.xml"} and discovery.is_local(own)


def test_the_profile_is_udp_on_loopback_only():
    root = ET.parse(discovery.loopback_profile()).getroot()
    ns = {"d": "http://www.eprosima.com"}
    transports = root.findall(".//d:transport_descriptor", ns)
    assert [t.findtext("d:type", namespaces=ns) for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].findall(".//d:address", ns)] == ["127.0.0.1"]
    participant = root.find(".//d:participant", ns)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext(".//d:useBuiltinTransports", namespaces=ns) == "false"
