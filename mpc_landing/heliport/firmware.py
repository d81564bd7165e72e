"""Build the heliport firmware and run it on a simulated ATmega8 (simavr).

``SimulatedHeliport`` starts ``firmware/sim/heliport_sim`` on the ELF, returns the
pseudo-terminal its UART0 is on (for :class:`~mpc_landing.heliport.client.HeliportClient`),
collects the servo pulses it streams, and stops the process when leaving its ``with`` block
(the harness also dies with its parent)::

    with SimulatedHeliport() as sim:
        with HeliportClient(sim.port) as h:
            print(h.status())
"""

from __future__ import annotations

import shutil
import subprocess
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware"


class FirmwareError(RuntimeError):
    """The firmware or the harness could not be built or started."""


@dataclass(frozen=True)
class Pulse:
    servo: int  # 0..3 (flaps 1..4)
    t_us: float  # simulated time of the rising edge
    width_us: float


def _make(target_dir: Path, tool: str, hint: str) -> None:
    if shutil.which(tool) is None:
        raise FirmwareError(f"{tool} not found: install {hint} (make test installs it)")
    r = subprocess.run(["make", "-s", "-C", str(target_dir)], capture_output=True, text=True)
    if r.returncode != 0:
        raise FirmwareError(f"building {target_dir} failed:\n{r.stderr.strip()}")


def build(firmware_dir: Path = FIRMWARE_DIR) -> tuple[Path, Path]:
    """``make`` the firmware (avr-gcc) and the harness (libsimavr); returns their paths."""
    _make(firmware_dir, "avr-gcc", "gcc-avr and avr-libc")
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        raise FirmwareError("simavr headers not found: install simavr and libsimavr-dev")
    _make(firmware_dir / "sim", "cc", "a C compiler")
    return firmware_dir / "heliport.elf", firmware_dir / "sim" / "heliport_sim"


class SimulatedHeliport:
    """The firmware running on simavr; ``port`` is its serial line."""

    def __init__(self, speed: float = 1.0, keep_pulses: int = 20000,
                 firmware_dir: Path = FIRMWARE_DIR, start_timeout: float = 10.0,
                 feedback: bool = True):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed, self.feedback = speed, feedback
        self._keep = keep_pulses
        self._dir = firmware_dir
        self._start_timeout = start_timeout
        self._proc: subprocess.Popen | None = None
        self.port: str | None = None
        self._pulses: deque[Pulse] = deque(maxlen=keep_pulses)
        self._lock = threading.Lock()

    def start(self) -> "SimulatedHeliport":
        elf, harness = build(self._dir)
        args = [str(harness), str(elf), "--speed", str(self.speed)]
        if not self.feedback:
            args.append("--no-feedback")
        self._proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                      stdin=subprocess.PIPE, text=True, bufsize=1)
        deadline = time.monotonic() + self._start_timeout
        while self.port is None:
            line = self._proc.stdout.readline()
            if not line:
                self.stop()
                raise FirmwareError("the simulated MCU exited before printing its port")
            if line.startswith("PORT "):
                self.port = line.split()[1]
            if time.monotonic() > deadline:
                self.stop()
                raise FirmwareError("the simulated MCU did not print its port in time")
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        return self

    def _drain(self) -> None:
        # Keep reading, or the pipe fills and the simulation freezes; until stop() closes it.
        try:
            for line in self._proc.stdout:
                if line.startswith("PULSE "):
                    _, s, t, w = line.split()
                    with self._lock:
                        self._pulses.append(Pulse(int(s), float(t), float(w)))
        except (ValueError, OSError):  # (the pipe closed under the read: stopped)
            pass

    def _command(self, line: str) -> None:
        if not self.running:
            raise FirmwareError("the simulated MCU is not running")
        try:
            self._proc.stdin.write(line + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise FirmwareError(f"the simulated MCU stopped taking commands: {exc}") from None

    def jam(self, flap: int, at_us: float = 1800.0) -> None:
        """The mechanics: flap ``flap`` (0..3) cannot close past ``at_us`` (a hull in its way);
        its potentiometer reads where it stalls."""
        if not 0 <= flap < 4:
            raise ValueError(f"flap must be 0..3, got {flap}")
        self._command(f"JAM {flap} {float(at_us)}")

    def free(self, flap: int) -> None:
        if not 0 <= flap < 4:
            raise ValueError(f"flap must be 0..3, got {flap}")
        self._command(f"FREE {flap}")

    def pulses(self) -> list[Pulse]:
        with self._lock:
            return list(self._pulses)

    def clear_pulses(self) -> None:
        with self._lock:
            self._pulses.clear()

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def stop(self) -> None:
        if self._proc is None:
            return
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=3)
        for pipe in (self._proc.stdin, self._proc.stdout):
            if pipe:
                try:
                    pipe.close()
                except OSError:
                    pass
        self._proc = None

    def __enter__(self) -> "SimulatedHeliport":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
