"""The heliport: the simulated MCU, serial commands, the working space."""

from __future__ import annotations

import json

from .common import Stages, UsageError, _emit, number


def cmd_heliport_sim(args) -> int:
    import signal
    import time

    from ..heliport.firmware import FirmwareError, SimulatedHeliport

    try:
        sim = SimulatedHeliport(speed=args.speed).start()
    except FirmwareError as exc:
        raise UsageError(str(exc)) from None
    print(f"PORT {sim.port}", flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    try:
        while not stop and sim.running:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        sim.stop()
    return 0


def _positions(values: list[str]) -> list[int]:
    """The four positions of ``set``, checked before the port is opened."""
    from ..heliport.protocol import encode_set_positions

    if len(values) != 4:
        raise UsageError(f"set: expected four positions A B C D, got {len(values)}")
    try:
        ints = [int(v) for v in values]
    except ValueError:
        raise UsageError(f"set: positions must be integers 0..255, got "
                         f"{' '.join(values)}") from None
    try:
        encode_set_positions(*ints)
    except ValueError as exc:
        raise UsageError(f"set: {exc}") from None
    return ints


def cmd_heliport(args) -> int:
    from ..heliport.client import HeliportClient, HeliportError

    ints = _positions(args.values) if args.action == "set" else None
    try:
        with HeliportClient(args.port, timeout=args.timeout) as h:
            if args.action == "status":
                st = h.status()
                _emit({"status": st.letter, "meaning": st.name.lower()}, args.json,
                      [f"{st.letter} ({st.name.lower().replace('_', ' ')})"])
            elif args.action == "positions":
                p = h.positions()
                _emit({"positions": list(p)}, args.json, [" ".join(map(str, p))])
            elif args.action == "set":
                h.set_positions(*ints)
                _emit({"sent": "I", "positions": ints}, args.json,
                      ["sent I " + " ".join(map(str, ints))])
            else:
                getattr(h, args.action)()
                letter = {"open": "O", "close": "C", "detach": "D"}[args.action]
                _emit({"sent": letter}, args.json, [f"sent {letter}"])
    except HeliportError as exc:
        raise UsageError(str(exc)) from None
    return 0


def cmd_heliport_workspace(args) -> int:
    from ..heliport.mechanics import MechanicsParams
    from ..heliport.study import workspace_table

    say = Stages(not args.json, 2)
    say("the thesis's closing sequence at yaw 0, 10, 20, 30 deg (MuJoCo)")
    rows = workspace_table(MechanicsParams(), sequence="thesis")
    say("our improved sequence (M 1) at the same yaws")
    rows += workspace_table(MechanicsParams(), sequence="improved")
    if args.json:
        print(json.dumps(rows))
        return 0
    print("simulated working space (hull centre, first attempt) against Table 2")
    print("sequence   yaw deg   side mm   thesis mm   difference")
    for r in rows:
        print(f"{r['sequence']:<9}  {r['yaw_deg']:7d}   {r['side_mm']:7.0f}   "
              f"{r['thesis_mm']:9.0f}   "
              f"{100 * (r['side_mm'] - r['thesis_mm']) / r['thesis_mm']:+9.1f} %")
    return 0


def add_parsers(sub) -> None:
    hp = sub.add_parser("heliport", help="the heliport: simulated MCU and serial commands")
    hsub = hp.add_subparsers(dest="what", required=True)
    hs = hsub.add_parser("sim", help="run the firmware on a simulated ATmega8; prints PORT")
    hs.add_argument("--speed", type=number(0.0, 1000.0), default=1.0, help="times real time")
    hs.set_defaults(func=cmd_heliport_sim)
    hw = hsub.add_parser("workspace", help="simulated working space per yaw (Table 2)")
    hw.add_argument("--json", action="store_true")
    hw.set_defaults(func=cmd_heliport_workspace)
    for action in ("status", "positions", "open", "close", "detach", "set"):
        ha = hsub.add_parser(action, help=f"{action} (serial command)")
        if action == "set":
            ha.add_argument("values", nargs="*", help="four positions 0 (open) .. 255 (closed)")
        ha.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
        ha.add_argument("--timeout", type=number(0.0, 3600.0, "s"), default=2.0,
                        help="seconds to wait for the heliport's reply")
        ha.add_argument("--json", action="store_true")
        ha.set_defaults(func=cmd_heliport, action=action)
