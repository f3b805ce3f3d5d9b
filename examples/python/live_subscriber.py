#!/usr/bin/env python3
"""Subscribe to the leg daemon's live state (and events) with PyPI `iceoryx2`.

The ctypes structures below mirror `leg::LiveState::v1` and `leg::LiveEvent::v1` byte for byte
(see docs/live-state.md). iceoryx2 refuses to connect if the type name, size or alignment differ.

    pip install iceoryx2==0.10.0
    python examples/python/live_subscriber.py                 # print samples at ~10 Hz
    python examples/python/live_subscriber.py --count 20 --json --events

Options: --service-prefix (default "leg"), --count N (stop after N samples), --rate HZ (print rate;
0 prints every sample received), --timeout S (give up if nothing arrives), --json (one JSON object
per line), --events (also print experiment/fault events), --check-layout (print the ctypes
layout as JSON and exit).
"""

import argparse
import ctypes
import json
import math
import sys
import time

import iceoryx2 as iox2


class LiveState(ctypes.Structure):
    """Mirror of `leg::LiveState::v1`: 208 bytes, 8-byte aligned, no padding."""

    _fields_ = [
        ("version", ctypes.c_uint32),  # offset 0
        ("size", ctypes.c_uint32),  # 4, == 208
        ("time_ns", ctypes.c_uint64),  # 8, CLOCK_MONOTONIC ns of the cycle
        ("cycle", ctypes.c_uint64),  # 16
        ("q2_optical", ctypes.c_double),  # 24, rad
        ("q1_hall", ctypes.c_double),  # 32, rad
        ("q2_hall", ctypes.c_double),  # 40, rad
        ("accel", ctypes.c_double * 3),  # 48, m/s^2 (sensor frame)
        ("gyro", ctypes.c_double * 3),  # 72, rad/s
        ("motor_current", ctypes.c_double),  # 96, A
        ("knee_torque_measured", ctypes.c_double),  # 104, N*m
        ("knee_torque_commanded", ctypes.c_double),  # 112, N*m
        ("phase", ctypes.c_uint32),  # 120, enum
        ("fault_flags", ctypes.c_uint32),  # 124, bitfield
        ("estimate_q1", ctypes.c_double),  # 128, rad
        ("estimate_q2", ctypes.c_double),  # 136, rad
        ("estimate_dq1", ctypes.c_double),  # 144, rad/s
        ("estimate_dq2", ctypes.c_double),  # 152, rad/s
        ("estimate_valid", ctypes.c_uint32),  # 160, 0/1
        ("reserved0", ctypes.c_uint32),  # 164
        ("publish_time_ns", ctypes.c_uint64),  # 168, CLOCK_MONOTONIC ns at send
        ("reserved", ctypes.c_uint64 * 4),  # 176
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; must match the Rust side exactly."""
        return "leg::LiveState::v1"


class LiveEvent(ctypes.Structure):
    """Mirror of `leg::LiveEvent::v1`: 128 bytes, 8-byte aligned."""

    _fields_ = [
        ("version", ctypes.c_uint32),  # 0
        ("kind", ctypes.c_uint32),  # 4: 1 started, 2 finished, 3 phase changed, 4 fault
        ("time_ns", ctypes.c_uint64),  # 8
        ("cycle", ctypes.c_uint64),  # 16
        ("seq", ctypes.c_uint64),  # 24
        ("phase", ctypes.c_uint32),  # 32
        ("fault_flags", ctypes.c_uint32),  # 36
        ("text", ctypes.c_uint8 * 88),  # 40, UTF-8, NUL-padded
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name; must match the Rust side exactly."""
        return "leg::LiveEvent::v1"


PHASES = ["idle", "preparing", "ramp_in", "identification", "validation", "ramp_out", "finished", "aborted"]
EVENT_KINDS = {1: "experiment_started", 2: "experiment_finished", 3: "phase_changed", 4: "fault"}


def _num(x: float):
    """JSON has no NaN: unavailable values become null."""
    return None if math.isnan(x) else x


def state_to_dict(s: LiveState) -> dict:
    """A JSON-friendly copy of one sample."""
    return {
        "version": s.version,
        "size": s.size,
        "time_ns": s.time_ns,
        "cycle": s.cycle,
        "q2_optical": _num(s.q2_optical),
        "q1_hall": _num(s.q1_hall),
        "q2_hall": _num(s.q2_hall),
        "accel": [_num(v) for v in s.accel],
        "gyro": [_num(v) for v in s.gyro],
        "motor_current": _num(s.motor_current),
        "knee_torque_measured": _num(s.knee_torque_measured),
        "knee_torque_commanded": _num(s.knee_torque_commanded),
        "phase": s.phase,
        "phase_name": PHASES[s.phase] if s.phase < len(PHASES) else None,
        "fault_flags": s.fault_flags,
        "estimate_q1": _num(s.estimate_q1),
        "estimate_q2": _num(s.estimate_q2),
        "estimate_dq1": _num(s.estimate_dq1),
        "estimate_dq2": _num(s.estimate_dq2),
        "estimate_valid": s.estimate_valid,
        "publish_time_ns": s.publish_time_ns,
        "latency_ns": time.monotonic_ns() - s.publish_time_ns,
    }


def event_to_dict(e: LiveEvent) -> dict:
    """A JSON-friendly copy of one event."""
    raw = bytes(e.text).split(b"\0", 1)[0]
    return {
        "event": EVENT_KINDS.get(e.kind),
        "kind": e.kind,
        "seq": e.seq,
        "time_ns": e.time_ns,
        "cycle": e.cycle,
        "phase": e.phase,
        "fault_flags": e.fault_flags,
        "text": raw.decode("utf-8", "replace"),
    }


def layout() -> dict:
    """The ctypes layout, to compare with `leg live-demo --print-layout`."""
    fields = []
    for name, ctype in LiveState._fields_:
        f = getattr(LiveState, name)
        fields.append({"name": name, "offset": f.offset, "size": f.size})
    return {
        "type_name": LiveState.type_name(),
        "size": ctypes.sizeof(LiveState),
        "align": ctypes.alignment(LiveState),
        "fields": fields,
    }


def open_services(node, prefix: str, events: bool):
    """Open (never create) the live-state service and, optionally, the events service."""
    state_service = (
        node.service_builder(iox2.ServiceName.new(f"{prefix}/live/state"))
        .publish_subscribe(LiveState)
        .open()
    )
    state_sub = state_service.subscriber_builder().create()
    event_sub = None
    if events:
        ev_service = (
            node.service_builder(iox2.ServiceName.new(f"{prefix}/live/events"))
            .publish_subscribe(LiveEvent)
            .open()
        )
        event_sub = ev_service.subscriber_builder().create()
    # Keep the service objects alive as long as the subscribers.
    return state_service, state_sub, event_sub


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--service-prefix", default="leg")
    ap.add_argument("--count", type=int, default=0, help="stop after N samples (0: run until Ctrl-C)")
    ap.add_argument("--rate", type=float, default=10.0, help="print rate in Hz; 0 prints every sample")
    ap.add_argument("--timeout", type=float, default=5.0, help="give up after S seconds without a sample")
    ap.add_argument("--json", action="store_true", help="print JSON lines")
    ap.add_argument("--events", action="store_true", help="also print events")
    ap.add_argument("--check-layout", action="store_true", help="print the ctypes layout as JSON and exit")
    args = ap.parse_args()

    if args.check_layout:
        print(json.dumps(layout()))
        return 0

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    node = iox2.NodeBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    try:
        _keep, state_sub, event_sub = open_services(node, args.service_prefix, args.events)
    except iox2.PublishSubscribeOpenError as e:
        print(f"no daemon is publishing live state under '{args.service_prefix}' ({e})", file=sys.stderr)
        return 2

    printed = 0
    last_seen = time.monotonic()
    next_print = 0.0
    while args.count == 0 or printed < args.count:
        if event_sub is not None:
            while True:
                ev = event_sub.receive()
                if ev is None:
                    break
                print(json.dumps(event_to_dict(ev.payload().contents)), flush=True)
        newest = None
        while True:
            sample = state_sub.receive()
            if sample is None:
                break
            # Copy out of shared memory before the sample is released.
            newest = LiveState.from_buffer_copy(sample.payload().contents)
            if args.rate == 0:
                break
        now = time.monotonic()
        if newest is None:
            if now - last_seen > args.timeout:
                print(f"no live-state sample for {args.timeout} s", file=sys.stderr)
                return 3
            time.sleep(0.001)
            continue
        last_seen = now
        if args.rate > 0 and now < next_print:
            time.sleep(0.001)
            continue
        next_print = now + (1.0 / args.rate if args.rate > 0 else 0.0)
        d = state_to_dict(newest)
        if args.json:
            print(json.dumps(d), flush=True)
        else:
            print(
                f"cycle {d['cycle']:>9}  phase {d['phase_name'] or d['phase']:<14} faults 0x{d['fault_flags']:08x}  "
                f"q2 {newest.q2_optical:+.4f} rad  q1(Hall) {newest.q1_hall:+.4f} rad  "
                f"tau_cmd {newest.knee_torque_commanded:+.3f} N*m",
                flush=True,
            )
        printed += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
