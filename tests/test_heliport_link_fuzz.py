"""The driver against a lying serial line: a fake heliport on a pseudo-terminal that goes
silent, answers garbage, splits, delays, drops or pads its replies, and vanishes.

Invariants over >= 1000 injected faults: no call outlives its bound, every failure is a
HeliportError, and a heliport that is not closed is never reported CLOSED -- by ``wait_for``
on either firmware, and by ``verified_status`` on one with the framed status (a lone garbage
byte ``C`` in place of the thesis's one-byte ``S`` reply is indistinguishable from the real
one: that is what ``F`` is for, and why ``wait_for`` wants ``S`` twice)."""

import os
import random
import select
import threading
import time
import tty
from concurrent.futures import ThreadPoolExecutor

from mpc_landing.heliport.client import HeliportClient, HeliportError
from mpc_landing.heliport.protocol import Status, encode_framed

TIMEOUT, RETRIES, QUIET = 0.06, 1, 0.005
FAULTS = ("silence", "garbage", "split", "late", "drop", "extra", "vanish")


class LyingHeliport:
    """A heliport whose true status never changes (``truth``: C, O or B -- a jammed one that
    answers B forever); with probability ``p_fault`` a reply suffers one of :data:`FAULTS`.
    ``framed``: it answers F (revision B), else only S and P (the thesis firmware)."""

    def __init__(self, truth: str, framed: bool, rng: random.Random, p_fault: float):
        self.truth, self.framed, self.rng, self.p_fault = truth, framed, rng, p_fault
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.faults: dict[str, int] = {}
        self.gone = False
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _positions(self):
        if self.truth == "C":
            return [255] * 4
        if self.truth == "O":
            return [0] * 4
        return [self.rng.choice((255, 67, 170, 79)) for _ in range(4)]  # 67 = "C", 79 = "O"

    def _reply(self, b: int) -> bytes:
        if b == ord("S"):
            return self.truth.encode()
        if b == ord("P"):
            return bytes(self._positions())
        if b == ord("F") and self.framed:
            jam = (0,) if self.truth == "B" and self.rng.random() < 0.5 else ()
            return encode_framed("J" if jam else self.truth, self._positions(), True, True, jam)
        return b""

    def _send(self, data: bytes) -> None:
        if data:
            os.write(self.master, data)

    def _run(self):
        rng = self.rng
        while not self._stop.is_set() and not self.gone:
            if not select.select([self.master], [], [], 0.02)[0]:
                continue
            try:
                request = os.read(self.master, 64)
            except OSError:
                return
            for b in request:
                reply = self._reply(b)
                if not reply or rng.random() >= self.p_fault:
                    self._send(reply)
                    continue
                fault = rng.choice(FAULTS)
                self.faults[fault] = self.faults.get(fault, 0) + 1
                if fault == "garbage":
                    self._send(bytes(rng.randrange(256) for _ in range(rng.randint(1, 9))))
                elif fault == "split":
                    k = rng.randint(1, len(reply))
                    self._send(reply[:k])
                    time.sleep(rng.uniform(0, 2 * TIMEOUT))
                    self._send(reply[k:])
                elif fault == "late":
                    time.sleep(rng.uniform(TIMEOUT, 3 * TIMEOUT))
                    self._send(reply)
                elif fault == "drop":
                    i = rng.randrange(len(reply))
                    self._send(reply[:i] + reply[i + 1:])
                elif fault == "extra":
                    self._send(reply + bytes(rng.randrange(256) for _ in range(rng.randint(1, 4))))
                elif fault == "vanish":
                    self.gone = True
                    os.close(self.master)
                    os.close(self.slave)  # the device and its port are gone
                    return
                # silence: nothing

    def close(self):
        self._stop.set()
        self._t.join(timeout=2)
        if not self.gone:
            os.close(self.master)
            os.close(self.slave)


def _session(seed: int) -> dict:
    rng = random.Random(seed)
    truth = rng.choice("COB")
    dev = LyingHeliport(truth, framed=rng.random() < 0.5, rng=random.Random(seed + 1),
                        p_fault=0.6)
    out = {"ops": 0, "false_closed": [], "over_bound": [], "foreign": [], "faults": {},
           "s_only_single_false": 0}
    try:
        h = HeliportClient(dev.port, timeout=TIMEOUT, retries=RETRIES, quiet=QUIET)
    except HeliportError:
        dev.close()
        return out
    request = TIMEOUT + QUIET + 0.01  # one try: drain, write, read, the trailing check
    with h:
        for _ in range(30):
            op = rng.choice(("status", "positions", "wait"))
            t0 = time.monotonic()
            try:
                if op == "status":
                    bound = 2 * (RETRIES + 1) * request  # (the first call probes F)
                    got = h.verified_status()
                elif op == "positions":
                    bound = (RETRIES + 1) * request
                    got = h.positions()
                else:
                    bound = 0.2 + 3 * (RETRIES + 1) * request
                    got = h.wait_for(Status.CLOSED, 0.2, poll=0.01)
            except HeliportError:
                got = None
            except Exception as exc:  # noqa: BLE001 - the invariant: nothing else escapes
                out["foreign"].append(f"{op}: {type(exc).__name__}: {exc}")
                got = None
            dt = time.monotonic() - t0
            out["ops"] += 1
            if dt > bound + 0.5:  # (+0.5 s: a shared, loaded machine)
                out["over_bound"].append((op, round(dt, 3), round(bound, 3)))
            if got == Status.CLOSED and truth != "C":
                if op == "wait" or h._framed:
                    out["false_closed"].append((seed, op, truth))
                else:
                    out["s_only_single_false"] += 1
            if dev.gone and op == "wait":
                break
    dev.close()
    out["faults"] = dev.faults
    return out


def test_no_hang_and_no_false_closed_over_a_thousand_faults():
    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(_session, range(0, 2 * 200, 2)))
    faults = sum(sum(r["faults"].values()) for r in results)
    kinds = {k for r in results for k in r["faults"]}
    assert faults >= 1000 and kinds == set(FAULTS), (faults, kinds)
    assert [x for r in results for x in r["foreign"]] == []
    assert [x for r in results for x in r["over_bound"]] == []
    assert [x for r in results for x in r["false_closed"]] == []
    print(f"\n{len(results)} sessions, {sum(r['ops'] for r in results)} calls, {faults} faults "
          f"injected; s-only single-call false C: "
          f"{sum(r['s_only_single_false'] for r in results)}")
