"""The official Python Zenoh client against teleop-bridge: decodes the ROS 2 CDR messages
with `struct` from the ROS 2 IDL layout, the ground truth's JSON with `json` and its native
bytes with `struct` from the layout docs/DRIVER.md pins (all independently of the bridge's
encoders), and publishes garbage on a native key.

  python3 zenoh_client.py listen ENDPOINT NAMESPACE COUNT   -> one JSON line per message
  python3 zenoh_client.py garbage ENDPOINT KEY COUNT        -> publishes COUNT bad samples
"""
import json
import math
import struct
import sys
import threading
import time

import zenoh


class Cdr:
    """XCDR1 little-endian reader; alignment counts from after the 4-byte header."""

    def __init__(self, data):
        if data[:4] != b"\x00\x01\x00\x00":
            raise ValueError(f"encapsulation header {data[:4].hex()} is not CDR_LE")
        self.b = data[4:]
        self.o = 0

    def _align(self, n):
        self.o += (-self.o) % n

    def _take(self, fmt, n):
        self._align(n)
        (v,) = struct.unpack_from("<" + fmt, self.b, self.o)
        self.o += n
        return v

    def i32(self):
        return self._take("i", 4)

    def u32(self):
        return self._take("I", 4)

    def f64(self):
        return self._take("d", 8)

    def string(self):
        n = self.u32()
        s = self.b[self.o : self.o + n]
        self.o += n
        assert s[-1:] == b"\x00", "string without its NUL"
        return s[:-1].decode()

    def header(self):
        return {"sec": self.i32(), "nanosec": self.u32(), "frame_id": self.string()}

    def done(self):
        assert self.o == len(self.b), f"{len(self.b) - self.o} bytes left over"


def joint_state(r):
    m = r.header()
    m["name"] = [r.string() for _ in range(r.u32())]
    m["position"] = [r.f64() for _ in range(r.u32())]
    m["velocity"] = [r.f64() for _ in range(r.u32())]
    m["effort"] = [r.f64() for _ in range(r.u32())]
    return m


def wrench(r):
    m = r.header()
    m["force"] = [r.f64() for _ in range(3)]
    m["torque"] = [r.f64() for _ in range(3)]
    return m


def pose(r):
    m = r.header()
    m["position"] = [r.f64() for _ in range(3)]
    m["orientation"] = [r.f64() for _ in range(4)]
    return m


# GroundTruthMsg (contract v3, 192 bytes, little endian), field by field as docs/DRIVER.md's
# appendix lists it: sequence, session, time, hand_force[3], intent_point[3],
# true_wrench[6], contact_force[3], clearance, contact_ticks, contact_events, sub_task,
# gesteme, script_entry, phase, contacts, _pad[4].
TRUTH = struct.Struct("<QQd3d3d6d3ddQQiiiII4x")
assert TRUTH.size == 192


def truth_native(data):
    if len(data) != TRUTH.size:
        raise ValueError(f"a truth has {TRUTH.size} bytes, got {len(data)}")
    v = TRUTH.unpack(data)
    return {
        "sequence": v[0],
        "session": v[1],
        "time": v[2],
        "hand_force": list(v[3:6]),
        "clearance": v[18] if math.isfinite(v[18]) else None,  # +inf: an empty scene
        "sub_task": v[21],
        "phase": v[24],
        "contacts": v[25],
    }


def truth_json(data):
    m = json.loads(data)
    for key in ("sequence", "time", "sub_task", "sub_task_name", "phase", "hand_force"):
        if key not in m:
            raise ValueError(f"truth JSON without {key}: {m}")
    return m


def session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def listen(endpoint, ns, count):
    cdr = {"joint_states": joint_state, "wrench": wrench, "tool_pose": pose}
    raw = {"truth": truth_json, "teleop/v3/truth": truth_native}
    decoders = {**cdr, **raw}
    seen = {k: 0 for k in decoders}
    lock = threading.Lock()
    done = threading.Event()
    out = []

    def on(topic):
        def cb(sample):
            data = bytes(sample.payload.to_bytes())
            with lock:
                if seen[topic] >= count:
                    return
                if topic in cdr:
                    r = Cdr(data)
                    m = cdr[topic](r)
                    r.done()
                else:
                    m = raw[topic](data)
                m["topic"] = topic
                out.append(json.dumps(m))
                seen[topic] += 1
                if all(v >= count for v in seen.values()):
                    done.set()

        return cb

    s = session(endpoint)
    subs = [s.declare_subscriber(f"{ns}/{t}", on(t)) for t in decoders]
    ok = done.wait(30)
    with lock:
        for line in out:
            print(line)
    sys.stdout.flush()
    del subs
    s.close()
    sys.exit(0 if ok else 3)


def garbage(endpoint, key, count):
    s = session(endpoint)
    time.sleep(1.0)  # let the route to the bridge's subscriber establish
    for k in range(count):
        s.put(key, bytes([k % 256]) * (3 + k))
        time.sleep(0.01)
    time.sleep(0.3)
    s.close()


if __name__ == "__main__":
    what, endpoint, arg, count = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    {"listen": listen, "garbage": garbage}[what](endpoint, arg, count)
