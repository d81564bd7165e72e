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
                 firmware_dir: Path = FIRMWARE_DIR, start_timeout: float = 10.0):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = speed
        self._keep = keep_pulses
        self._dir = firmware_dir
        self._start_timeout = start_timeout
        self._proc: subprocess.Popen | None = None
        self.port: str | None = None
        self._pulses: deque[Pulse] = deque(maxlen=keep_pulses)
        self._lock = threading.Lock()

    def start(self) -> "SimulatedHeliport":
        elf, harness = build(self._dir)
        self._proc = subprocess.Popen([str(harness), str(elf), "--speed", str(self.speed)],
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                      stdin=subprocess.DEVNULL, text=True, bufsize=1)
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
        # Keep reading, or the pipe fills and the simulation freezes.
        for line in self._proc.stdout:
            if line.startswith("PULSE "):
                _, s, t, w = line.split()
                with self._lock:
                    self._pulses.append(Pulse(int(s), float(t), float(w)))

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
        if self._proc.stdout:
            self._proc.stdout.close()
        self._proc = None

    def __enter__(self) -> "SimulatedHeliport":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
