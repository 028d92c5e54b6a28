"""walker_sim/data/fastdds_profile.xml: the writer and reader settings the lockstep stack relies on,
that a participant listens on UDP only (no shared-memory port of its own: see the file), and Fast
DDS itself accepts the file (an element it does not know makes it drop the whole profile, silently
for the nodes, which then run on Fast DDS's defaults).

ROS_DOMAIN_ID 199; localhost discovery only.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from walker_sim.ros_runtime import FASTDDS_PROFILE

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _ns(sec: ET.Element | None) -> int:
    assert sec is not None
    return int(sec.findtext("p:sec", "0", NS)) * 1_000_000_000 + int(sec.findtext("p:nanosec", "0", NS))


def test_profile_settings() -> None:
    root = ET.parse(FASTDDS_PROFILE).getroot()
    pub = root.find("p:publisher[@is_default_profile='true']", NS)
    sub = root.find("p:subscriber[@is_default_profile='true']", NS)
    assert pub is not None and sub is not None
    # heartbeats every 5 ms (acknowledgement points and repairs), none piggybacked on each DATA
    assert _ns(pub.find("p:times/p:heartbeatPeriod", NS)) == 5_000_000
    assert pub.findtext("p:qos/p:disable_heartbeat_piggyback", None, NS) == "true"
    # the nack suppression timer is not restarted (a wake-up of the event thread) per sample
    assert 1_000_000 <= _ns(pub.find("p:times/p:nackSupressionDuration", NS)) <= 5_000_000
    assert _ns(sub.find("p:times/p:heartbeatResponseDelay", NS)) == 0
    # every participant's unicast locators: one UDPv4 locator (any address, default port)
    part = root.find("p:participant[@is_default_profile='true']", NS)
    assert part is not None
    # a starting participant announces itself for 2 s, not 0.5 s (a loaded peer misses 5 announcements)
    announce = part.find("p:rtps/p:builtin/p:discovery_config/p:initialAnnouncements", NS)
    assert announce is not None and int(announce.findtext("p:count", "0", NS)) == 20
    assert _ns(announce.find("p:period", NS)) == 100_000_000
    locators = part.findall("p:rtps/p:defaultUnicastLocatorList/p:locator/*", NS)
    assert [loc.tag for loc in locators] == [f"{{{NS['p']}}}udpv4"] and len(locators[0]) == 0


PROBE = """
import os
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("profile_probe")
node.create_publisher(String, "probe", 10)
node.create_subscription(String, "probe", lambda m: None, 10)
# a shared-memory port this process listens on holds its lock file open
fds = "/dev/fd"
links = [os.readlink(f"{fds}/{fd}") for fd in os.listdir(fds) if os.path.islink(f"{fds}/{fd}")]
print("listening on", sorted(link for link in links if "fastrtps_port" in link))
node.destroy_node()
rclpy.shutdown()
print("probe done")
"""


def _probe(profile: Path) -> str:
    env = dict(
        os.environ,
        FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
        ROS_DOMAIN_ID="199",
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=60, check=True
    )
    return out.stdout + out.stderr


def test_fast_dds_parses_the_profile(tmp_path: Path) -> None:
    out = _probe(FASTDDS_PROFILE)
    assert "probe done" in out and "XMLPARSER" not in out and "Error" not in out, out
    # the probe can fail: a misspelt element is reported
    bad = tmp_path / "bad.xml"
    bad.write_text(FASTDDS_PROFILE.read_text().replace("disable_heartbeat_piggyback", "disable_piggyback"))
    assert "XMLPARSER" in _probe(bad)


def test_a_participant_has_no_shared_memory_port(tmp_path: Path) -> None:
    assert "listening on []" in _probe(FASTDDS_PROFILE)
    # without the participant profile, Fast DDS listens on shared-memory ports too
    root = ET.parse(FASTDDS_PROFILE).getroot()
    part = root.find("p:participant", NS)
    assert part is not None
    root.remove(part)
    shm = tmp_path / "shm.xml"
    ET.ElementTree(root).write(shm)
    assert "listening on ['/dev/shm/fastrtps_port" in _probe(shm)
