"""An independent CiA 402 drive for the interop test, built on Python's `canopen` package.

A `canopen.LocalNode` with an object dictionary built here (CiA 301 communication objects, PDO
parameters, the CiA 402 objects of cyclic synchronous torque), on python-can's `slcan` interface
(which sends no acknowledgements). The script tracks the CiA 402 state machine from controlword
writes (SDO or RPDO), answers every SYNC while operational with the TPDOs the master mapped, and
integrates a toy knee (inertia + damping) under the received torque to produce position feedback.

Manufacturer object 0x2000 (UNSIGNED32) takes commands: 1 = stop the heartbeat, 2 = print the
JSON report on stdout and exit.

Usage: can_cia402_peer.py --port /dev/pts/N [--node 5]
"""

import argparse
import json
import math
import struct
import sys
import threading
import time

import canopen
from canopen import objectdictionary as odm
from canopen.sdo import SdoAbortedError

U8, U16, U32, I8, I16, I32 = (odm.UNSIGNED8, odm.UNSIGNED16, odm.UNSIGNED32,
                              odm.INTEGER8, odm.INTEGER16, odm.INTEGER32)
RATED_TORQUE_MNM = 60
GEAR = 51.0
COUNTS_PER_RAD = 4096 * GEAR / (2 * math.pi)


def var(name, index, sub, dtype, access="rw", default=0, pdo=False):
    v = odm.ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.default = default
    v.pdo_mappable = pdo
    return v


def build_od(node_id):
    od = odm.ObjectDictionary()
    od.add_object(var("Device type", 0x1000, 0, U32, "ro", 0x00020192))
    od.add_object(var("Error register", 0x1001, 0, U8, "ro", 0))
    od.add_object(var("Producer heartbeat time", 0x1017, 0, U16, "rw", 0))
    ident = odm.ODRecord("Identity", 0x1018)
    ident.add_member(var("Number of entries", 0x1018, 0, U8, "ro", 4))
    for sub, (name, val) in enumerate(
            [("Vendor-ID", 0x0000_0CA1), ("Product code", 0x0402_00A5),
             ("Revision number", 0x0002_0001), ("Serial number", 0x00C0_FFEE)], start=1):
        ident.add_member(var(name, 0x1018, sub, U32, "ro", val))
    od.add_object(ident)
    for n in range(4):
        for comm, mapping, base in ((0x1400 + n, 0x1600 + n, 0x200 + 0x100 * n),
                                    (0x1800 + n, 0x1A00 + n, 0x180 + 0x100 * n)):
            rec = odm.ODRecord(f"PDO comm {comm:04X}", comm)
            rec.add_member(var("Highest sub-index", comm, 0, U8, "ro", 2))
            rec.add_member(var("COB-ID", comm, 1, U32, "rw", 0x8000_0000 | (base + node_id)))
            rec.add_member(var("Transmission type", comm, 2, U8, "rw", 0xFF))
            od.add_object(rec)
            rec = odm.ODRecord(f"PDO map {mapping:04X}", mapping)
            rec.add_member(var("Number of entries", mapping, 0, U8, "rw", 0))
            for s in range(1, 9):
                rec.add_member(var(f"Entry {s}", mapping, s, U32, "rw", 0))
            od.add_object(rec)
    for index, name, dtype, access in [
            (0x2000, "Test command", U32, "rw"),
            (0x603F, "Error code", U16, "ro"),
            (0x6040, "Controlword", U16, "rw"),
            (0x6041, "Statusword", U16, "ro"),
            (0x6060, "Modes of operation", I8, "rw"),
            (0x6061, "Modes of operation display", I8, "ro"),
            (0x6064, "Position actual value", I32, "ro"),
            (0x606C, "Velocity actual value", I32, "ro"),
            (0x6071, "Target torque", I16, "rw"),
            (0x6072, "Max torque", U16, "rw"),
            (0x6076, "Motor rated torque", U32, "ro"),
            (0x6077, "Torque actual value", I16, "ro"),
            (0x6078, "Current actual value", I16, "ro")]:
        default = RATED_TORQUE_MNM if index == 0x6076 else (1000 if index == 0x6072 else 0)
        od.add_object(var(name, index, 0, dtype, access, default, pdo=index >= 0x6000))
    return od


# CiA 402 states: name -> statusword bits.
SW = {"NOT_READY": 0x0000, "SWITCH_ON_DISABLED": 0x0040, "READY": 0x0021, "SWITCHED_ON": 0x0023,
      "OPERATION_ENABLED": 0x0027, "QUICK_STOP": 0x0007, "FAULT_REACTION": 0x000F, "FAULT": 0x0008}


class Drive:
    def __init__(self, node_id):
        self.node_id = node_id
        self.lock = threading.RLock()
        self.state = "SWITCH_ON_DISABLED"
        self.last_cw = 0
        self.transitions = []
        self.mode = 0
        self.target = 0
        self.max_torque = 1000
        self.q = 0.0
        self.qd = 0.0
        self.syncs = 0
        self.rpdos = 0
        self.torques = []
        self.pdo_writes = []
        self.done = threading.Event()
        self.node = None

    def go(self, to):
        if to != self.state:
            self.transitions.append([self.state, to])
            self.state = to

    def controlword(self, cw):
        edge = (cw & 0x80) and not (self.last_cw & 0x80)
        self.last_cw = cw
        s = self.state
        if s == "FAULT":
            if edge:
                self.go("SWITCH_ON_DISABLED")
            return
        if cw & 0x80:
            return
        dv = (cw & 0x02) == 0
        qs = not dv and (cw & 0x04) == 0
        sd = not dv and not qs and (cw & 0x01) == 0
        en = (cw & 0x0F) == 0x0F
        so = (cw & 0x0F) == 0x07
        nxt = {
            "SWITCH_ON_DISABLED": "READY" if sd else s,
            "READY": "SWITCH_ON_DISABLED" if (dv or qs) else ("OPERATION_ENABLED" if en else ("SWITCHED_ON" if so else s)),
            "SWITCHED_ON": "SWITCH_ON_DISABLED" if (dv or qs) else ("READY" if sd else ("OPERATION_ENABLED" if en else s)),
            "OPERATION_ENABLED": "SWITCH_ON_DISABLED" if dv else ("QUICK_STOP" if qs else ("READY" if sd else ("SWITCHED_ON" if so else s))),
            "QUICK_STOP": "SWITCH_ON_DISABLED" if dv else ("OPERATION_ENABLED" if en else s),
        }.get(s, s)
        self.go(nxt)

    def statusword(self):
        sw = SW[self.state] | 0x0200
        if self.state in ("READY", "SWITCHED_ON", "OPERATION_ENABLED", "QUICK_STOP", "FAULT_REACTION"):
            sw |= 0x0010
        return sw

    # --- object dictionary callbacks ---
    def on_read(self, index, subindex, od):
        with self.lock:
            if index == 0x6041:
                return self.statusword()
            if index == 0x6061:
                return self.mode
            if index == 0x6064:
                return int(round(self.q * COUNTS_PER_RAD))
            if index == 0x606C:
                return int(round(self.qd * GEAR * 60 / (2 * math.pi)))
            if index == 0x6077:
                return self.applied_permille() if self.state == "OPERATION_ENABLED" else 0
            if index == 0x6078:
                return 0
        return None

    def on_write(self, index, subindex, od, data):
        with self.lock:
            if 0x1400 <= index <= 0x1A03:
                self.pdo_writes.append([index, subindex, data.hex()])
                if 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
                    comm = index - 0x200
                    cob = struct.unpack("<I", self.node.get_data(comm, 1))[0]
                    if not cob & 0x8000_0000:
                        raise SdoAbortedError(0x0601_0000)  # mapping of a valid PDO
                    if subindex > 0 and self.node.get_data(index, 0)[0] != 0:
                        raise SdoAbortedError(0x0800_0022)  # entries only while the count is zero
            if index == 0x6040:
                self.controlword(struct.unpack("<H", data)[0])
            elif index == 0x6060:
                mode = struct.unpack("<b", data)[0]
                if mode != 10:
                    raise SdoAbortedError(0x0609_0030)
                self.mode = mode
            elif index == 0x6071:
                self.target = struct.unpack("<h", data)[0]
            elif index == 0x6072:
                self.max_torque = struct.unpack("<H", data)[0]
            elif index == 0x2000:
                cmd = struct.unpack("<I", data)[0]
                if cmd == 1:
                    self.node.nmt.stop_heartbeat()
                elif cmd == 2:
                    self.done.set()

    def applied_permille(self):
        return max(-self.max_torque, min(self.max_torque, self.target))

    # --- PDO handling ---
    def mapping(self, map_index):
        n = self.node.get_data(map_index, 0)[0]
        out = []
        for s in range(1, n + 1):
            e = struct.unpack("<I", self.node.get_data(map_index, s))[0]
            out.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
        return out

    def on_rpdo(self, can_id, data, timestamp):
        if self.node.nmt.state != "OPERATIONAL":
            return
        with self.lock:
            for k in range(4):
                cob = struct.unpack("<I", self.node.get_data(0x1400 + k, 1))[0]
                if cob & 0x8000_0000 or (cob & 0x7FF) != can_id:
                    continue
                at = 0
                for index, sub, bits in self.mapping(0x1600 + k):
                    n = bits // 8
                    self.node.set_data(index, sub, bytes(data[at:at + n]))
                    at += n
                self.rpdos += 1

    def on_sync(self, can_id, data, timestamp):
        if self.node.nmt.state != "OPERATIONAL":
            return
        with self.lock:
            permille = self.applied_permille() if (self.state == "OPERATION_ENABLED" and self.mode == 10) else 0
            tau = permille * 1e-3 * RATED_TORQUE_MNM * 1e-3 * GEAR
            self.torques.append(permille)
            dt = 0.001
            self.qd += dt * (tau - 0.05 * self.qd) / 0.02
            self.q += dt * self.qd
            self.syncs += 1
            frames = []
            for k in range(4):
                cob = struct.unpack("<I", self.node.get_data(0x1800 + k, 1))[0]
                tt = self.node.get_data(0x1800 + k, 2)[0]
                if cob & 0x8000_0000 or not 1 <= tt <= 240 or self.syncs % tt:
                    continue
                payload = b""
                for index, sub, bits in self.mapping(0x1A00 + k):
                    payload += self.node.get_data(index, sub)[: bits // 8]
                frames.append((cob & 0x7FF, payload))
        for cob, payload in frames:
            self.node.network.send_message(cob, payload)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", required=True)
    ap.add_argument("--node", type=int, default=5)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()

    drive = Drive(args.node)
    node = canopen.LocalNode(args.node, build_od(args.node))
    drive.node = node
    node.add_read_callback(drive.on_read)
    node.add_write_callback(drive.on_write)
    network = canopen.Network()
    network.connect(interface="slcan", channel=args.port, bitrate=1_000_000, sleep_after_open=0)
    network.add_node(node)
    network.subscribe(0x080, drive.on_sync)
    for k in range(4):
        network.subscribe(0x200 + 0x100 * k + args.node, drive.on_rpdo)
    node.nmt.send_command(0x81)  # reset: boot-up message
    node.nmt.send_command(0x80)  # pre-operational
    print("peer ready", file=sys.stderr, flush=True)
    ok = drive.done.wait(args.timeout)
    with drive.lock:
        report = {
            "finished": ok,
            "syncs": drive.syncs,
            "rpdos": drive.rpdos,
            "torques": drive.torques,
            "transitions": drive.transitions,
            "state": drive.state,
            "mode": drive.mode,
            "max_torque": drive.max_torque,
            "pdo_writes": drive.pdo_writes,
            "tpdo1_map": drive.mapping(0x1A00),
            "tpdo2_map": drive.mapping(0x1A01),
            "rpdo1_map": drive.mapping(0x1600),
            "nmt": node.nmt.state,
        }
    node.nmt.stop_heartbeat()
    network.disconnect()
    print(json.dumps(report))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
