"""Decode a `leg sim` MCAP session channel by channel with only `mcap` + `mcap-protobuf-support`
and check message counts and values against the interchange CSV of the same simulation.

usage: recorder_decode.py SESSION.mcap SESSION.csv
Prints a JSON summary on success; exits non-zero with a message on any mismatch.
"""

import csv
import json
import math
import sys
import tomllib

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    mcap_path, csv_path = sys.argv[1], sys.argv[2]
    with open(csv_path, newline="") as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    n = len(rows)

    by_topic = {}
    schemas = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section (file not finished?)")
        for ch in summary.channels.values():
            schemas[ch.topic] = (summary.schemas[ch.schema_id].name, ch.message_encoding,
                                 summary.schemas[ch.schema_id].encoding)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message, decoded))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}

    expected_schemas = {
        "/drive/feedback": "leg.recorder.v1.DriveFeedback",
        "/sensors/board": "leg.recorder.v1.SensorSample",
        "/control/torque_command": "leg.recorder.v1.TorqueCommand",
        "/loop/timing": "leg.recorder.v1.LoopTiming",
        "/experiment/events": "leg.recorder.v1.ExperimentEvent",
        "/faults": "leg.recorder.v1.Fault",
        "/estimate/live": "leg.recorder.v1.LiveEstimate",
        "/recorder/stats": "leg.recorder.v1.RecorderStats",
    }
    for topic, name in expected_schemas.items():
        if topic not in schemas:
            fail(f"channel {topic} missing")
        if schemas[topic] != (name, "protobuf", "protobuf"):
            fail(f"channel {topic}: schema {schemas[topic]}, want {name}/protobuf")

    counts = {t: len(v) for t, v in by_topic.items()}
    for topic in ["/drive/feedback", "/sensors/board", "/control/torque_command", "/loop/timing"]:
        if counts.get(topic, 0) != n:
            fail(f"{topic}: {counts.get(topic, 0)} messages, CSV has {n} rows")
    if counts.get("/experiment/events", 0) != 2:
        fail(f"expected start+stop events, got {counts.get('/experiment/events', 0)}")

    rig = tomllib.loads(metadata["rig"]["toml"])
    cal = metadata["calibration"]
    hall_bits = rig["sensors"]["hall"]["bits"]
    span = 2 ** hall_bits
    pivot_zero = rig["sensors"]["hall"]["pivot_zero_counts"]
    if int(cal["hall_span"]) != span:
        fail("calibration hall_span disagrees with the rig")
    opt_per_rad = float(cal["optical_counts_per_rad"])
    noisy = metadata["experiment"]["noise"] == "true"
    if "rig.toml" not in attachments or "experiment.json" not in attachments:
        fail(f"attachments: {sorted(attachments)}")

    sensors = by_topic["/sensors/board"]
    drive = by_topic["/drive/feedback"]
    torque = by_topic["/control/torque_command"]
    for k, row in enumerate(rows):
        msg, s = sensors[k]
        _, d = drive[k]
        _, c = torque[k]
        if s.seq != k or d.seq != k or c.seq != k:
            fail(f"row {k}: seq {s.seq}/{d.seq}/{c.seq}")
        if msg.log_time != s.host_time_ns or abs(msg.log_time - round(row["t"] * 1e9)) > 1:
            fail(f"row {k}: log time {msg.log_time} vs t = {row['t']}")
        pairs = [
            ("t", s.board_time_s), ("tau2", s.tau2_meas_nm), ("q2_opt", d.q2_opt_rad),
            ("q1_hall", s.q1_hall_rad), ("q2_hall", s.q2_hall_rad),
            ("ax", s.accel_x_m_s2), ("ay", s.accel_y_m_s2), ("az", s.accel_z_m_s2),
            ("gx", s.gyro_x_rad_s), ("gy", s.gyro_y_rad_s), ("gz", s.gyro_z_rad_s),
        ]
        for col, v in pairs:
            if v != row[col]:
                fail(f"row {k} {col}: MCAP {v!r} != CSV {row[col]!r}")
        if not (s.raw_valid and d.raw_valid):
            fail(f"row {k}: raw fields not marked valid in a simulated session")
        # Raw counts are consistent with the calibrated values.
        if noisy:
            q1 = (s.hall_pivot_counts - pivot_zero) * 2 * math.pi / span
            q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
            if abs(q1 - s.q1_hall_rad) > 1e-9:
                fail(f"row {k}: hall counts {s.hall_pivot_counts} give {q1}, SI {s.q1_hall_rad}")
            if abs(d.position_counts / opt_per_rad - d.q2_opt_rad) > 1e-12:
                fail(f"row {k}: optical counts {d.position_counts} vs q2_opt {d.q2_opt_rad}")
            lsb = float(cal["accel_lsb_m_s2"])
            if abs(s.accel_y_counts * lsb - s.accel_y_m_s2) > 1e-9:
                fail(f"row {k}: accel counts {s.accel_y_counts} vs {s.accel_y_m_s2}")
        else:
            if abs(d.position_counts / opt_per_rad - d.q2_opt_rad) > 0.5 / opt_per_rad + 1e-12:
                fail(f"row {k}: optical counts {d.position_counts} far from q2_opt {d.q2_opt_rad}")
        if d.statusword != 0x0237:
            fail(f"row {k}: statusword {d.statusword:#x}")
        if abs(c.tau2_cmd_nm) > rig["limits"]["knee_torque_nm"] + 1e-12:
            fail(f"row {k}: command {c.tau2_cmd_nm} beyond the limit")

    print(json.dumps({"rows": n, "counts": counts, "noisy": noisy,
                      "metadata": sorted(metadata), "attachments": sorted(attachments)}))


if __name__ == "__main__":
    main()
