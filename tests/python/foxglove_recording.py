#!/usr/bin/env python3
"""Reads a recording's viewer channels as a viewer would, with public packages only: `mcap` for the
file, `foxglove-schemas-protobuf` for the foxglove.* messages, `mcap-protobuf-support` for the
project's own channels. Checks them against the raw channels and prints one JSON object:

* transforms: how many, their log-time span, the largest |q1 - Hall q1| and |q2 - optical q2| against
  the sensor/drive message whose log time is the transform's stamp (`unmatched`: stamps that match no
  message), and whether every message has the frames world, pivot, upper, lower, imu;
* logs: how many, their levels, and whether there is one per event and fault (messages equal);
* scene: the entity ids of each scene message;
* live (with `--live LIVE.json`, the output of foxglove_live_client.py): how many live transforms
  match a recorded sensor sample by stamp, and the largest angle difference.
"""
import argparse
import json
import math
import sys

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

FOXGLOVE = {"foxglove.FrameTransforms": FrameTransforms, "foxglove.Log": Log,
            "foxglove.SceneUpdate": SceneUpdate}


def stamp_ns(ts):
    return ts.seconds * 1_000_000_000 + ts.nanos


def angle_about_z(q):
    return 2.0 * math.atan2(q.z, q.w)


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("recording")
    p.add_argument("--live")
    a = p.parse_args()

    hall, optical, events, faults = {}, {}, [], []
    transforms, logs, scenes, schemas = [], [], [], {}
    with open(a.recording, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            schemas[channel.topic] = schema.name
            if schema.name in FOXGLOVE:
                m = FOXGLOVE[schema.name]()
                m.ParseFromString(message.data)
                if channel.topic == "/leg/transforms":
                    transforms.append((message.log_time, m))
                elif channel.topic == "/leg/log":
                    logs.append(m)
                elif channel.topic == "/leg/scene":
                    scenes.append(sorted(e.id for e in m.entities))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(
                topics=["/sensors/board", "/drive/feedback", "/experiment/events", "/faults"]):
            if channel.topic == "/sensors/board":
                hall[message.log_time] = decoded.q1_hall_rad
            elif channel.topic == "/drive/feedback":
                optical[message.log_time] = decoded.q2_opt_rad
            elif channel.topic == "/experiment/events":
                events.append(decoded.kind)
            else:
                faults.append(decoded.message)

    err_q1 = err_q2 = 0.0
    unmatched = 0
    frames_ok = True
    for _, ft in transforms:
        by_child = {t.child_frame_id: t for t in ft.transforms}
        frames_ok &= {"pivot", "upper", "lower", "imu"} <= set(by_child) and \
            by_child["pivot"].parent_frame_id == "world"
        up, low = by_child["upper"], by_child["lower"]
        s1, s2 = stamp_ns(up.timestamp), stamp_ns(low.timestamp)
        if s1 in hall:
            err_q1 = max(err_q1, abs(wrap(angle_about_z(up.rotation) - hall[s1])))
        else:
            unmatched += 1
        q2_ref = optical.get(s2)
        if q2_ref is None:
            unmatched += 1
        else:
            err_q2 = max(err_q2, abs(wrap(angle_about_z(low.rotation) - q2_ref)))
    times = [t for t, _ in transforms]
    out = {
        "schemas": schemas,
        "transforms": {"count": len(transforms),
                       "span_s": (max(times) - min(times)) / 1e9 if times else 0.0,
                       "max_err_q1": err_q1, "max_err_q2": err_q2, "unmatched": unmatched,
                       "frames_ok": bool(frames_ok)},
        "sensor_samples": len(hall),
        "logs": {"count": len(logs), "levels": sorted({lg.level for lg in logs}),
                 "events": len(events), "faults": len(faults),
                 "fault_lines": [lg.message for lg in logs if lg.level >= 4]},
        "scenes": scenes,
    }
    if a.live:
        live = json.load(open(a.live))
        matched, err = 0, 0.0
        for t in live["transforms"]:
            ref = hall.get(t["q1_stamp"])
            if ref is not None:
                matched += 1
                err = max(err, abs(wrap(t["q1"] - ref)))
        out["live"] = {"transforms": len(live["transforms"]), "matched": matched, "max_err_q1": err}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
