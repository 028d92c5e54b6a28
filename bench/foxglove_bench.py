"""foxglove_bridge benchmark (issue 12): what serving the stack to Foxglove costs the stack.

The lockstep real-time factor of `walker bringup` (simulator + UVPDW controller + analysis, 500 Hz,
10 s of sim time, no recorder) without the bridge, with `--foxglove` and no client, with a
WebSocket client (``websockets``, in a thread of this process) subscribed to the topics of the
shipped layout (config/foxglove_layout.json: what the Foxglove app with that layout watches), and
with one subscribed to every channel; plus the messages per second that client received.
Medians of 5 runs, each in a fresh Python process.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from walker_analysis import bringup

RUNS = 5
DURATION = 10.0
ROOT = Path(__file__).resolve().parents[1]


def layout_topics() -> set[str]:
    layout = json.loads((ROOT / "config" / "foxglove_layout.json").read_text())
    topics: set[str] = set()
    for config in layout["configById"].values():
        topics |= {p["value"].partition(".")[0] for p in config.get("paths", [])}
        topics |= {config[k].partition(".")[0] for k in ("topicToRender", "topicPath") if k in config}
        topics |= set(config.get("topics", {}))
    return topics


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Client(threading.Thread):
    """Connects (retrying), subscribes to every advertised channel, counts message frames."""

    def __init__(self, port: int, only: set[str] | None) -> None:
        super().__init__(daemon=True)
        self.port, self.stop, self.frames, self.first, self.last = port, threading.Event(), 0, 0.0, 0.0
        self.only = only

    def run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        import websockets

        while not self.stop.is_set():
            try:
                async with websockets.connect(
                    f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"]
                ) as ws:
                    await self._read(ws)
                return
            except OSError:
                await asyncio.sleep(0.2)
            except websockets.ConnectionClosed:
                return

    async def _read(self, ws: Any) -> None:
        next_id = 1
        while not self.stop.is_set():
            try:
                raw = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                unknown = msg.get("message", "") if msg["op"] == "status" else ""
                if unknown.startswith("Unknown channel ID: "):  # subscribed too soon: again
                    await asyncio.sleep(0.05)
                    sub = {"id": next_id, "channelId": int(unknown.rsplit(" ", 1)[-1])}
                    next_id += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                elif msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        if self.only is not None and ch["topic"] not in self.only:
                            continue
                        subs.append({"id": next_id, "channelId": ch["id"]})
                        next_id += 1
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                self.frames += 1
                self.last = time.monotonic()
                self.first = self.first or self.last


def run_once(foxglove: bool, client: bool, only: set[str] | None = None) -> tuple[float, float]:
    port = free_port()
    argv = ["--duration", repr(DURATION), "--quiet"]
    if foxglove:
        argv += ["--foxglove", "--foxglove-port", str(port)]
    args = bringup.build_parser().parse_args(argv)
    plan = bringup.make_plan(args)
    reader = Client(port, only) if client else None
    if reader is not None:
        reader.start()
    with open(os.devnull, "w") as quiet:
        rc, state = bringup.run_plan(plan, args, out=quiet)
    rate = 0.0
    if reader is not None:
        reader.stop.set()
        reader.join(timeout=10)
        rate = reader.frames / max(reader.last - reader.first, 1e-9)
    if rc != 0 or state.finished is None:
        raise RuntimeError(f"run failed (exit code {rc})")
    return float(state.finished["rtf"]), rate


def run_in_fresh_process(foxglove: bool, client: bool, only: set[str] | None) -> tuple[float, float]:
    """run_once in a new Python process: a second walker bringup run (run_plan) in one process
    once received none of a composed simulator's status events (README, Known limits)."""
    spec = json.dumps({"foxglove": foxglove, "client": client, "only": sorted(only) if only else None})
    out = subprocess.run(
        [sys.executable, __file__, "--one", spec], capture_output=True, text=True, check=False, env=os.environ
    )
    if out.returncode != 0:
        raise RuntimeError(f"run failed (exit code {out.returncode}): {out.stderr[-2000:]}")
    rtf, rate = json.loads(out.stdout.strip().splitlines()[-1])
    return float(rtf), float(rate)


def main() -> int:
    if sys.argv[1:2] == ["--one"]:
        spec = json.loads(sys.argv[2])
        only = set(spec["only"]) if spec["only"] is not None else None
        print(json.dumps(run_once(spec["foxglove"], spec["client"], only)))
        return 0
    os.environ.setdefault("ROS_DOMAIN_ID", "98")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rows = []
    for label, fox, client, only in (
        ("stack alone", False, False, None),
        ("with foxglove_bridge, no client", True, False, None),
        ("with foxglove_bridge, a client on the layout's topics", True, True, layout_topics()),
        ("with foxglove_bridge, a client on every channel", True, True, None),
    ):
        runs = [run_in_fresh_process(fox, client, only) for _ in range(RUNS)]
        rtf = statistics.median(r[0] for r in runs)
        rate = statistics.median(r[1] for r in runs)
        rows.append((label, rtf, rate, [r[0] for r in runs]))
    base = rows[0][1]
    print(f"lockstep stack at 500 Hz, {DURATION:g} s of sim time, medians of {RUNS} runs")
    for label, rtf, rate, all_rtf in rows:
        extra = f"; client got {rate:,.0f} msg/s" if rate else ""
        runs = ", ".join(f"{r:.2f}" for r in all_rtf)
        print(f"  {label:<54} real-time factor {rtf:.2f}x ({rtf / base:.0%} of alone; runs {runs}){extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
