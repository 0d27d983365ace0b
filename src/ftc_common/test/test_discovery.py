"""ftc_common.discovery: the environment that keeps a graph on this machine without shared memory."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from ftc_common import discovery


def test_the_default_becomes_the_loopback_profile():
    for env in ({}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
                {"ROS_AUTOMATIC_DISCOVERY_RANGE": "localhost"}):
        discovery.keep_local(env)
        assert env[discovery.RANGE_ENV] == "SYSTEM_DEFAULT"
        assert env[discovery.PROFILES_ENV] == str(discovery.loopback_profile())
        assert discovery.is_local(env)


def test_a_wider_range_or_a_profile_of_ones_own_is_left_alone():
    subnet = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    discovery.keep_local(subnet)
    assert subnet == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert not discovery.is_local(subnet)
    own = {discovery.PROFILES_ENV: "/etc/my_fastdds.xml"}
    discovery.keep_local(own)
    assert own == {discovery.PROFILES_ENV: "/etc/my_fastdds.xml"}
    # SYSTEM_DEFAULT with another profile says nothing about where discovery reaches
    assert not discovery.is_local({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", **own})
    assert discovery.is_local({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **own})


def test_force_local_overrides_a_wider_range():
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    discovery.force_local(env)
    assert discovery.is_local(env) and env[discovery.RANGE_ENV] == "SYSTEM_DEFAULT"
    already = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
               discovery.PROFILES_ENV: str(discovery.loopback_profile())}
    before = dict(already)
    discovery.force_local(already)
    assert already == before


def test_the_profile_is_udp_on_loopback_only():
    root = ET.parse(discovery.loopback_profile()).getroot()
    ns = {"d": "http://www.eprosima.com"}
    transports = root.findall(".//d:transport_descriptor", ns)
    assert [t.findtext("d:type", namespaces=ns) for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].findall(".//d:address", ns)] == ["127.0.0.1"]
    participant = root.find(".//d:participant", ns)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext(".//d:useBuiltinTransports", namespaces=ns) == "false"
