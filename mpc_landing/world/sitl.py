"""Real autopilots in software-in-the-loop: ArduCopter SITL and PX4 SITL (SIH), each run as a
child process in a scratch directory, every MAVLink port pointed at a loopback client, and
ended on every exit path (``stop``, the context manager, the interpreter's exit, and the
parent's death: the child has ``PR_SET_PDEATHSIG``).

Each autopilot gets two links: the **lander's** (what a companion computer sees: the
autopilot's telemetry, commands) and the **truth** link, which only the simulated world reads
(:mod:`.sitl_world`: the vehicle's true pose from the simulation's own state message).

* ArduCopter (``arducopter``, the ``sitl`` board): ``--serial0 udpclient`` to the lander,
  ``--serial1 udpclient`` to the truth, ``--serial2 none``; ``--speedup K``; the defaults are
  ArduPilot's ``copter.parm`` beside the binary plus this module's own file (precision landing
  from MAVLink, ``PLND_TYPE`` 1, and the scenario's ``SIM_WIND_*``).
* PX4 (``bin/px4``, ``px4_sitl_default``, airframe 10040 ``sihsim_quadx``): it sends its
  onboard link to 127.0.0.1:14540+N (PX4's own port, instance N); its GCS link (port 18570+N)
  streams to whoever speaks to it first on loopback: the truth link; ``PX4_SIM_SPEED_FACTOR``
  is its speed-up.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path


class SitlError(RuntimeError):
    """A SITL binary that cannot be found or run."""


@dataclass(frozen=True)
class SitlKind:
    name: str  # "ardupilot-sitl" or "px4-sitl"
    autopilot: str  # the MAVLink client's name for it: "ardupilot" or "px4"
    env: str  # the environment variable naming the binary
    build: str  # how to get the binary


KINDS = {
    "ardupilot-sitl": SitlKind(
        "ardupilot-sitl", "ardupilot", "ARDUPILOT_SITL",
        "ArduPilot's own build: git clone https://github.com/ArduPilot/ardupilot && cd ardupilot "
        "&& ./waf configure --board sitl && ./waf copter (the binary is build/sitl/bin/"
        "arducopter; copter.parm is Tools/autotest/default_params/copter.parm: put it beside "
        "the binary)"),
    "px4-sitl": SitlKind(
        "px4-sitl", "px4", "PX4_SITL",
        "PX4's own build: git clone https://github.com/PX4/PX4-Autopilot && cd PX4-Autopilot && "
        "make px4_sitl_default (the binary is build/px4_sitl_default/bin/px4, its ROMFS "
        "build/px4_sitl_default/etc)"),
}

# ArduCopter: the lander's and the truth's UDP ports (instance N adds 10 N)
ARDUPILOT_PORTS = (14720, 14721)
# PX4's own: the onboard link sends to 14540 + N; its GCS link listens on 18570 + N and sends
# to 14550 (every instance: so the truth link binds its own port, 14600 + N, and speaks first)
PX4_PORTS = (14540, 14600)
PX4_GCS_PORT = 18570


def kind_of(name: str) -> SitlKind:
    if name not in KINDS:
        raise SitlError(f"SITL vehicle: one of {', '.join(KINDS)}, got {name!r}")
    return KINDS[name]


def sitl_binary(kind: str, path: str | os.PathLike | None = None) -> Path:
    """The SITL binary of ``kind``: ``path``, else the environment variable (``ARDUPILOT_SITL``,
    ``PX4_SITL``); a :class:`SitlError` saying how to get one when neither names a file."""
    k = kind_of(kind)
    given = path or os.environ.get(k.env)
    if not given:
        raise SitlError(f"{k.name}: no binary: pass --sitl PATH or set {k.env}. To get one, "
                        f"{k.build}")
    p = Path(given).expanduser()
    if not p.is_file() or not os.access(p, os.X_OK):
        raise SitlError(f"{k.name}: {p} is not an executable file ({k.env} or --sitl). To get "
                        f"one, {k.build}")
    return p.resolve()


def _die_with_parent() -> None:  # (runs in the child, before exec)
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class SitlProcess:
    """One SITL autopilot.  ``params``: extra default parameters (name -> value: ArduPilot
    writes them into the defaults file, PX4 ignores them here: the client sets them over
    MAVLink).  ``lander_endpoint`` and ``truth_endpoint`` are where to listen (``udpin``)."""

    def __init__(self, kind: str, binary, speedup: float = 5.0, instance: int = 0,
                 params: dict | None = None):
        self.kind = kind_of(kind)
        self.binary = sitl_binary(kind, binary)
        if not 1.0 <= speedup <= 50.0:
            raise SitlError(f"speedup must be in [1, 50], got {speedup!r}")
        if not 0 <= instance <= 9:
            raise SitlError(f"instance must be in 0-9, got {instance!r}")
        self.speedup, self.instance = float(speedup), int(instance)
        self.params = dict(params or {})
        if self.kind.autopilot == "ardupilot":
            lander, truth = (p + 10 * instance for p in ARDUPILOT_PORTS)
        else:
            lander, truth = (p + instance for p in PX4_PORTS)
        self.lander_endpoint = f"udpin:127.0.0.1:{lander}"
        self.truth_endpoint = f"udpin:127.0.0.1:{truth}"
        # where the truth link sends first (PX4 then streams its GCS link to it), or None
        self.truth_peer = None if self.kind.autopilot == "ardupilot" else \
            ("127.0.0.1", PX4_GCS_PORT + instance)
        self.scratch: Path | None = None
        self.proc: subprocess.Popen | None = None
        self._log = None

    # --- life ----------------------------------------------------------------------------
    def _ardupilot_args(self) -> list[str]:
        defaults = self.binary.parent / "copter.parm"
        if not defaults.is_file():
            raise SitlError(f"ardupilot-sitl: {defaults} is missing: ArduPilot's "
                            f"Tools/autotest/default_params/copter.parm belongs beside the "
                            f"binary")
        own = self.scratch / "mpc_landing.parm"
        own.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
        lander, truth = (int(e.rsplit(":", 1)[1]) for e in
                         (self.lander_endpoint, self.truth_endpoint))
        return [str(self.binary), "-w", "--model", "+", "--speedup", f"{self.speedup:g}",
                "--defaults", f"{defaults},{own}", "-I", str(self.instance),
                "--serial0", f"udpclient:127.0.0.1:{lander}",
                "--serial1", f"udpclient:127.0.0.1:{truth}", "--serial2", "none"]

    def _px4_args(self) -> tuple[list[str], dict]:
        etc = self.binary.parent.parent / "etc"
        if not (etc / "init.d-posix" / "rcS").is_file():
            raise SitlError(f"px4-sitl: no ROMFS at {etc} (init.d-posix/rcS): keep the build's "
                            f"bin/ and etc/ together")
        env = {**os.environ, "PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx",
               "PX4_SIM_SPEED_FACTOR": f"{self.speedup:g}"}
        return [str(self._px4_bin()), "-d", "-i", str(self.instance), str(etc)], env

    def _px4_bin(self) -> Path:
        """A ``bin/`` in the scratch directory: the binary and its ``px4-<module>`` client
        links (the startup script runs each module as one).  A build copied without its
        symbolic links (each ``px4-*`` a file holding "px4") works from here too."""
        bindir = self.scratch / "bin"
        bindir.mkdir()
        shutil.copy2(self.binary, bindir / "px4")
        for f in self.binary.parent.iterdir():
            if not f.name.startswith("px4-"):
                continue
            if f.name.endswith(".sh"):
                shutil.copy2(f, bindir / f.name)
            elif f.is_symlink() or f.stat().st_size <= 8:
                (bindir / f.name).symlink_to("px4")
        return bindir / "px4"

    def start(self) -> "SitlProcess":
        self.scratch = Path(tempfile.mkdtemp(prefix=f"mpc-landing-{self.kind.name}-"))
        if self.kind.autopilot == "ardupilot":
            args, env = self._ardupilot_args(), None
        else:
            args, env = self._px4_args()
        self._log = open(self.scratch / "sitl.log", "wb")
        try:
            self.proc = subprocess.Popen(args, cwd=self.scratch, env=env, stdin=subprocess.DEVNULL,
                                         stdout=self._log, stderr=subprocess.STDOUT,
                                         preexec_fn=_die_with_parent)
        except OSError as exc:
            self.stop()
            raise SitlError(f"{self.kind.name}: cannot run {self.binary}: {exc}") from None
        atexit.register(self.stop)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_tail(self, lines: int = 5) -> str:
        """The last lines the autopilot printed."""
        if self.scratch is None or not (self.scratch / "sitl.log").is_file():
            return ""
        text = (self.scratch / "sitl.log").read_bytes().decode(errors="replace")
        return " | ".join(text.strip().splitlines()[-lines:])

    def stop(self) -> None:
        """End the autopilot (SIGTERM to its process group, SIGKILL after 5 s) and delete its
        scratch directory.  Safe to call twice."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(5.0)
            except (ProcessLookupError, PermissionError):
                pass
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5.0)
        if self._log is not None:
            self._log.close()
            self._log = None
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None
        atexit.unregister(self.stop)

    def __enter__(self) -> "SitlProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_for(condition, timeout: float, what: str, proc: SitlProcess | None = None,
             poll: float = 0.02):
    """Poll ``condition()`` until it returns a true value (returned) or ``timeout`` wall
    seconds pass (a :class:`SitlError` naming ``what``; also when ``proc`` died)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if proc is not None and not proc.alive():
            raise SitlError(f"{proc.kind.name} exited while waiting for {what}: "
                            f"{proc.log_tail()}")
        time.sleep(poll)
    tail = f" (its last words: {proc.log_tail()})" if proc is not None else ""
    raise SitlError(f"no {what} within {timeout:g} s{tail}")
