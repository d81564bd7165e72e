"""Long commands show their stages on a terminal and keep quiet when piped or in --json."""

import fcntl
import json
import os
import pty
import struct
import subprocess
import sys
import termios

import pytest

from mpc_landing.cli.common import Stages


def _run_with_terminal_stderr(argv, timeout=120):
    """Run the CLI with stderr on a pseudo-terminal (as in a shell), stdout piped."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # (a terminal's
    try:  # size: tqdm draws to its width)
        p = subprocess.run([sys.executable, "-m", "mpc_landing.cli", *argv], stdout=subprocess.PIPE,
                           stderr=slave, timeout=timeout, text=True)
        os.close(slave)
        slave = None
        chunks = []
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # (EIO: the terminal's other end is closed and drained)
                break
            if not chunk:
                break
            chunks.append(chunk)
        return p.returncode, p.stdout, b"".join(chunks).decode()
    finally:
        if slave is not None:
            os.close(slave)
        os.close(master)


def test_stages_on_a_terminal_and_quiet_in_json_or_a_pipe():
    code, out, err = _run_with_terminal_stderr(["bench", "loop", "--seconds", "1"])
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 2 and lines[0].startswith("[1/2] mpc: ") and \
        lines[1].startswith("[2/2] lqr-k3: ") and lines[1].rstrip().endswith(" s)"), err
    code, out, err = _run_with_terminal_stderr(["bench", "loop", "--seconds", "1", "--json"])
    assert code == 0 and err.strip() == "" and set(json.loads(out)) == {"mpc", "lqr-k3"}
    p = subprocess.run([sys.executable, "-m", "mpc_landing.cli", "bench", "loop", "--seconds",
                        "1"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stderr == ""  # (piped: the result alone)


@pytest.mark.pool
def test_the_seed_runner_s_bar_only_on_a_terminal():
    argv = ["land", "--scenario", "s0_calm", "--seeds", "2", "--workers", "1"]
    code, out, err = _run_with_terminal_stderr(argv)
    assert code == 0 and "trial" in err and "%|" in err  # (tqdm's bar)
    p = subprocess.run([sys.executable, "-m", "mpc_landing.cli", *argv], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and p.stderr == "" and "2/2 landed" in p.stdout


def test_stages_count_and_time(capsys):
    class Tty:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    t = Tty()
    say = Stages(True, 3, stream=t)
    say("one")
    say("two")
    assert t.text.splitlines()[0].startswith("[1/3] one (") and "[2/3] two (" in t.text
    quiet = Tty()
    Stages(False, 3, stream=quiet)("one")
    assert quiet.text == ""
