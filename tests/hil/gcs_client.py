"""A minimal ground station (pymavlink), run as its own process by the MAVLink tests.

usage: python gcs_client.py CONN [--set NAME=VALUE] [--after S] [--timeout S]

Waits for a HEARTBEAT, collects ATTITUDE, lists every parameter (PARAM_REQUEST_LIST), optionally
sets one (PARAM_SET) and waits for its PARAM_VALUE, then keeps recording ATTITUDE and
SERVO_OUTPUT_RAW for --after seconds, and prints one JSON summary line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("conn")
    ap.add_argument("--set", default=None)
    ap.add_argument("--after", type=float, default=1.0)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--set-after-ms", type=int, default=0, help="send the PARAM_SET once time_boot_ms passes this")
    a = ap.parse_args()
    m = mavutil.mavlink_connection(a.conn, source_system=255, source_component=190, dialect="common")
    print("ready", flush=True)
    out: dict = {"heartbeat": None, "attitude_before": [], "attitude_after": [], "servo_before": [],
                 "servo_after": [], "params": {}, "param_count": None, "set_reply": None, "types": {}}
    t_end = time.monotonic() + a.timeout
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=a.timeout)
    if hb is None:
        print(json.dumps(out))
        return
    out["heartbeat"] = {"sysid": hb.get_srcSystem(), "compid": hb.get_srcComponent(),
                        "autopilot": hb.autopilot, "type": hb.type}
    m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    m.mav.param_request_list_send(m.target_system, m.target_component)
    phase = "before"
    last_msg = time.monotonic()
    set_sent_at = None
    after_end = None
    while time.monotonic() < t_end:
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is None:
            if after_end is not None and time.monotonic() > after_end:
                break
            if time.monotonic() - last_msg > 2.0 and out["heartbeat"]:
                break                                   # the vehicle went quiet: it is done
            continue
        last_msg = time.monotonic()
        kind = msg.get_type()
        out["types"][kind] = out["types"].get(kind, 0) + 1
        if kind == "ATTITUDE":
            out[f"attitude_{phase}"].append([msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw])
        elif kind == "SERVO_OUTPUT_RAW":
            out[f"servo_{phase}"].append([msg.time_usec, msg.servo1_raw, msg.servo2_raw, msg.servo3_raw,
                                          msg.servo4_raw])
        elif kind == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            if set_sent_at is not None and name == a.set.split("=")[0].upper():
                out["set_reply"] = [name, msg.param_value]
                phase = "after"
                after_end = time.monotonic() + a.after
            else:
                out["params"][name] = msg.param_value
                out["param_count"] = msg.param_count
        boot_ms = out["attitude_before"][-1][0] if out["attitude_before"] else 0
        if (a.set and set_sent_at is None and out["param_count"] and boot_ms >= a.set_after_ms
                and len(out["params"]) >= out["param_count"] and len(out["attitude_before"]) > 10):
            name, value = a.set.split("=")
            m.mav.param_set_send(m.target_system, m.target_component, name.upper().encode(), float(value),
                                 mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            set_sent_at = time.monotonic()
        if not a.set and out["param_count"] and len(out["params"]) >= out["param_count"] and \
                len(out["attitude_before"]) > 10:
            break
        if after_end is not None and time.monotonic() > after_end:
            break
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
