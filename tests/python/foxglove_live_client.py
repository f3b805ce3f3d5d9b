#!/usr/bin/env python3
"""A Foxglove WebSocket viewer stand-in built only from public packages (`websockets`, and
`foxglove-schemas-protobuf` for decoding): connects to a live endpoint with the Foxglove SDK
subprotocol, subscribes to every channel it advertises, and collects until a log line contains
`--until` (or `--seconds` pass). Prints one JSON object: the server's info, the channels advertised,
messages per topic, every /leg/transforms message decoded (q1 and q2 with the stamps of the samples
they came from, as the frame transforms carry them), the log lines, the scene's entity ids.

`--stall` subscribes and then never reads again (a viewer that hangs), for `--seconds`.
"""
import argparse
import asyncio
import json
import math
import struct
import sys
import time

import websockets
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01


def stamp_ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos


def angle_about_z(q):
    return 2.0 * math.atan2(q.z, q.w)


async def run(args):
    out = {"server_info": None, "channels": [], "counts": {}, "transforms": [], "logs": [],
           "scene_entities": [], "subprotocol": None, "saw_until": False}
    subs = {}
    async with websockets.connect(args.url, subprotocols=[SUBPROTOCOL], max_size=None,
                                  open_timeout=10) as ws:
        out["subprotocol"] = ws.subprotocol
        deadline = time.monotonic() + args.seconds
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=max(0.01, deadline - time.monotonic()))
            except (TimeoutError, asyncio.TimeoutError):
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "serverInfo":
                    out["server_info"] = m
                elif m.get("op") == "advertise":
                    new = []
                    for c in m["channels"]:
                        sid = len(subs) + 1
                        subs[sid] = c
                        out["channels"].append({k: c.get(k) for k in
                                                ("topic", "encoding", "schemaName", "schemaEncoding")})
                        new.append({"id": sid, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    print("subscribed", file=sys.stderr, flush=True)
                    if args.stall:
                        # A viewer that hangs: the socket stays open, nothing is read any more.
                        await asyncio.sleep(max(0.0, deadline - time.monotonic()))
                        break
                continue
            if not msg or msg[0] != OP_MESSAGE_DATA:
                continue
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            payload = msg[13:]
            topic = subs[sid]["topic"]
            out["counts"][topic] = out["counts"].get(topic, 0) + 1
            if topic == "/leg/transforms":
                ft = FrameTransforms()
                ft.ParseFromString(payload)
                by_child = {t.child_frame_id: t for t in ft.transforms}
                up, low = by_child["upper"], by_child["lower"]
                out["transforms"].append({
                    "log_time": log_time,
                    "q1": angle_about_z(up.rotation), "q1_stamp": stamp_ns(up.timestamp),
                    "q2": angle_about_z(low.rotation), "q2_stamp": stamp_ns(low.timestamp),
                    "l1": -low.translation.y,
                    "frames": sorted(by_child),
                })
            elif topic == "/leg/log":
                lg = Log()
                lg.ParseFromString(payload)
                out["logs"].append({"level": lg.level, "message": lg.message, "log_time": log_time})
                if args.until and args.until in lg.message:
                    out["saw_until"] = True
                    break
            elif topic == "/leg/scene":
                su = SceneUpdate()
                su.ParseFromString(payload)
                out["scene_entities"] = sorted(e.id for e in su.entities)
    json.dump(out, sys.stdout)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("url")
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--until", help="stop once a log line contains this text")
    p.add_argument("--stall", action="store_true")
    asyncio.run(run(p.parse_args()))


if __name__ == "__main__":
    main()
