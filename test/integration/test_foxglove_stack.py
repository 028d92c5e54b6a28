"""`walker bringup --foxglove`: the whole stack live over the Foxglove WebSocket protocol.

A real client (``websockets``, subprotocol ``foxglove.sdk.v1``) connects to the bridge that bringup
started (port 0: the bridge prints the one it got), sees every topic the shipped layout
(config/foxglove_layout.json) names advertised, and decodes joint_states from the stack.
ROS_DOMAIN_ID 61; localhost discovery only.
"""

from __future__ import annotations

import asyncio
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import websockets
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

REPO = Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"


def layout_topics() -> set[str]:
    layout = json.loads((REPO / "config" / "foxglove_layout.json").read_text())
    topics: set[str] = set()
    for config in layout["configById"].values():
        topics |= {p["value"].partition(".")[0] for p in config.get("paths", [])}
        topics |= {config[k].partition(".")[0] for k in ("topicToRender", "topicPath") if k in config}
        topics |= set(config.get("topics", {}))
    return topics


def test_bringup_foxglove_serves_every_layout_topic() -> None:
    env = dict(
        os.environ, ROS_DOMAIN_ID="61", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONPATH=str(REPO)
    )
    # No duration: the run must outlast the client's discovery however slow the machine is; the
    # test stops it (SIGINT) as soon as the client has what it needs.
    cmd = [sys.executable, "-m", "walker_analysis.cli", "bringup", "--duration", "0", "--quiet"]
    cmd += ["--foxglove", "--foxglove-port", "0", "--mode", "realtime"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    lines: list[str] = []
    try:
        url = ""
        deadline = time.monotonic() + 60
        while not url and time.monotonic() < deadline and proc.poll() is None:
            if select.select([proc.stdout], [], [], 0.2)[0]:
                line = proc.stdout.readline()
                lines.append(line)
                if line.startswith("foxglove_bridge: serving"):
                    url = line.rsplit(" ", 1)[-1].strip()
        assert url.startswith("ws://127.0.0.1:"), "".join(lines)
        wanted = layout_topics()

        async def client() -> tuple[set[str], list[bytes]]:
            channels: dict[str, int] = {}
            data: list[bytes] = []
            subscribed = False
            async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
                end = time.monotonic() + 40
                while time.monotonic() < end and not (wanted <= set(channels) and len(data) >= 5):
                    try:
                        raw = await asyncio.wait_for(ws.recv(), 0.5)
                    except TimeoutError:
                        continue
                    except websockets.ConnectionClosed:
                        break  # the run ended: the bridge stopped
                    if isinstance(raw, str):
                        msg = json.loads(raw)
                        if msg["op"] == "advertise":
                            channels.update({c["topic"]: c["id"] for c in msg["channels"]})
                        elif msg["op"] == "status" and "Unknown channel ID" in msg.get("message", ""):
                            # subscribed within milliseconds of the advertisement: the SDK server
                            # had not registered the channel yet (README, known limits); again
                            await asyncio.sleep(0.1)
                            subscribed = False
                    elif raw[0] == 0x01:
                        data.append(bytes(raw[13:]))
                    if not subscribed and "/walker/joint_states" in channels:
                        sub = {"id": 1, "channelId": channels["/walker/joint_states"]}
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                        subscribed = True
            return set(channels), data

        advertised, data = asyncio.run(client())
        assert wanted <= advertised, f"not advertised: {sorted(wanted - advertised)}"
        assert {"/clock", "/diagnostics"} <= advertised
        states = [deserialize_message(d, JointState) for d in data]
        assert len(states) >= 5 and all(list(s.name) == ["stance_ankle", "hip"] for s in states)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
