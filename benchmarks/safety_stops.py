"""Each safety stop's reaction time against the emulator (in-process, loopback): K drills of
each kind, the drone's own state transitions timed on the wall clock.

    .venv/bin/python benchmarks/safety_stops.py [K] [VEHICLE]   (K = 3; ardrone, px4, ardupilot)

unplug: the drone's hover (its 250 ms rule) and landing (com lost, 2 s) from the unplugging;
silence: the link's hover and land commands (250 ms, 2 s) seen as the drone's transitions;
interrupt: Ctrl-C -> landing, the second Ctrl-C -> emergency (motors off);
geofence: the fence crossed (truth) -> landing; battery: the charge below 20 % -> landing;
abort: the sequencer's failure -> hover, and the landing after the abort's hover (0.5 s);
climb (an autopilot only): its land mode climbs -> hold, from the land request, and how far it
rose (truth).
For an autopilot, hover is its hold mode, landing its land mode, emergency its flight
termination; unplug's hold is the autopilot's setpoint timeout (COM_OF_LOSS_T 0.25 s), its
landing the companion-link timeout (COM_DL_LOSS_T 2 s after the last 1 Hz heartbeat).
"""

import json

import numpy as np

from mpc_landing.cli.common import Parser, count
from mpc_landing.trials.drills import DRILLS, run_drill


def measures(r):
    if r.kind == "unplug":
        return {"hover_s": r.reaction("HOVERING"), "land_s": r.reaction("LANDING")}
    if r.kind == "silence":
        return {"hover_s": r.reaction("HOVERING"), "land_s": r.reaction("LANDING")}
    if r.kind == "interrupt":
        return {"land_s": r.reaction("LANDING"),
                "emergency_s": r.reaction("EMERGENCY", r.stop_time("emergency"))}
    if r.kind in ("geofence", "battery"):
        return {"land_s": r.reaction("LANDING")}
    if r.kind == "abort":
        t = r.stop_time("hover")
        return {"hover_s": r.reaction("HOVERING", t),
                "land_after_hover_s": r.reaction("LANDING", r.stop_time("land"))}
    if r.kind == "climb":
        asked = next(t for t, s in r.transitions if s == "LANDING" and t >= r.injected)
        return {"hold_s": r.reaction("HOVERING", asked), "rise_m": r.rise}
    raise ValueError(r.kind)


def main() -> None:
    ap = Parser(prog="safety_stops", description=__doc__.splitlines()[0])
    ap.add_argument("k", type=count(1, 1000), nargs="?", default=3)
    ap.add_argument("vehicle", nargs="?", default="ardrone",
                    choices=("ardrone", "px4", "ardupilot"))
    args = ap.parse_args()
    k, vehicle = args.k, args.vehicle
    table = {}
    for kind in DRILLS:
        if kind == "climb" and vehicle == "ardrone":
            continue  # (an autopilot's land mode)
        rows = []
        for i in range(k):
            r = run_drill(kind, address="127.0.0.7", seed=i, vehicle=vehicle)
            m = measures(r)
            rows.append(m)
            print(json.dumps({"drill": kind, "seed": i, **m,
                              "stops": [s[1] for s in r.trial.stops]}), flush=True)
        table[kind] = {key: round(float(np.max([row[key] for row in rows])), 3)
                       for key in rows[0]}
    print(json.dumps({"vehicle": vehicle, "worst_of": k, "reactions_s": table}))


if __name__ == "__main__":
    main()
