"""The driver against a fake heliport on a pseudo-terminal: garbage, truncated replies."""

import os
import threading
import tty

import pytest

from mpc_landing.heliport.client import HeliportClient, HeliportError, HeliportTimeout
from mpc_landing.heliport.protocol import Status


class FakeHeliport:
    """Answers on the master side of a pty with a scripted reply per request byte."""

    def __init__(self, replies):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.replies = replies
        self.requests = []
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    @property
    def port(self):
        return os.ttyname(self.slave)

    def _run(self):
        while not self._stop:
            try:
                b = os.read(self.master, 1)
            except OSError:
                return
            self.requests.append(b)
            reply = self.replies.get(b)
            if callable(reply):
                reply = reply(len(self.requests))
            if reply:
                os.write(self.master, reply)

    def close(self):
        self._stop = True
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def fake():
    made = []

    def make(replies):
        f = FakeHeliport(replies)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def test_garbage_reply_is_named(fake):
    f = fake({b"S": b"x"})
    with HeliportClient(f.port, timeout=0.3, retries=1) as h:
        with pytest.raises(HeliportError, match=r"answered S wrongly.*b'x'.*2 tries"):
            h.status()


def test_truncated_positions_retry_then_fail(fake):
    f = fake({b"P": b"\x01\x02"})
    with HeliportClient(f.port, timeout=0.3, retries=2) as h:
        with pytest.raises(HeliportTimeout, match="got 2 of 4 bytes.*3 tries"):
            h.positions()


def test_retry_recovers_from_one_bad_answer(fake):
    f = fake({b"S": lambda n: b"?" if n == 1 else b"O"})
    with HeliportClient(f.port, timeout=0.3, retries=2) as h:
        assert h.status() == Status.OPEN


def test_wait_for_times_out_with_the_last_answer(fake):
    f = fake({b"S": b"B"})
    with HeliportClient(f.port, timeout=0.3) as h:
        with pytest.raises(HeliportTimeout, match="still answers B.*expected C"):
            h.wait_for(Status.CLOSED, 0.3)


def test_commands_are_single_letters(fake):
    f = fake({})
    with HeliportClient(f.port, timeout=0.3) as h:
        h.open()
        h.close()
        h.detach()
        h.set_positions(1, 2, 3, 4)
    import time

    time.sleep(0.1)
    assert b"".join(f.requests) == b"OCDI\x01\x02\x03\x04"


def test_missing_port_is_a_clear_error():
    with pytest.raises(HeliportError, match="cannot open serial port /dev/nonexistent"):
        HeliportClient("/dev/nonexistent")
