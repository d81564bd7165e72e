"""An emulated AR.Drone 2.0: the drone's own firmware behaviour over the simulated world.

No sockets here (:mod:`.emulator` puts this behind the protocol).  The world is
:class:`~mpc_landing.world.world.SimWorld` (the truth plant, the robot carrying the heliport,
contact and the centering mechanics), with the drone resting on the floor before take-off.
What the firmware does, from ``docs/ardrone.md``:

* control states LANDED -> TAKING_OFF -> HOVERING <-> FLYING -> LANDING -> LANDED; take-off
  climbs to ``TAKEOFF_ALTITUDE`` on the drone's own loops; ``AT*REF`` without the take-off
  bit lands (sinking at ``LANDING_SINK`` while holding its position);
* ``AT*PCMD`` with the progressive flag flies (fractions of the configured limits); flag 0,
  or no PCMD for ``HOVER_AFTER`` (250 ms), hovers: the drone holds still over the ground
  (its bottom-camera velocity loop, here a velocity damper on the true body velocity);
* no AT command at all for ``COM_LOST_AFTER`` (2 s): the com-lost bit, and an airborne drone
  lands; more than 50 ms without traffic sets the com-watchdog bit until ``AT*COMWDG``;
* a rising edge of the REF emergency bit cuts the motors (the emergency bit, LANDED once
  down) or, in emergency, resets it;
* ``AT*CONFIG`` sets the ACK bit until ``AT*CTRL=5``; ``general:navdata_demo`` leaves the
  bootstrap mode; ``general:navdata_options`` (a mask of option tags) adds phys_measures;
  the limit keys scale PCMD; ``control:altitude_max`` caps the climb.

Emulator simplifications, stated: the motors cut by an emergency let the drone sink at the
plant's limit rather than fall; contact under a down command stops the motors and reports
LANDED (the emulated firmware's ground detection), as does the firmware's own landing.
"""

from __future__ import annotations

import math
from dataclasses import replace

from ... import units
from ..scenario import Scenario
from ..world import SimWorld
from ...messages import Command, ControlState, Navdata
from ...protocols import ardrone as codec
from ...protocols.sequence import SequenceGate
from ...protocols.ardrone import (ACK_BIT, ALTITUDE_BIT, BATTERY_LOW_BIT, BOOTSTRAP_BIT,
                                  CAMERA_BIT, COM_LOST_BIT, COM_WATCHDOG_BIT, CONTROL_BIT,
                                  DEMO_BIT, EMERGENCY_BIT, FLYING_BIT, MOTORS_BIT, VIDEO_BIT)

TAKEOFF_ALTITUDE = 1.0  # m, where the firmware's take-off levels off
TAKEOFF_VZ = 0.7  # m/s
LANDING_SINK = 0.5  # m/s, the firmware's own landing
HOVER_AFTER = 0.25  # s without PCMD: hover
COM_WATCHDOG_AFTER = 0.05  # s without traffic: state bit 30
COM_LOST_AFTER = 2.0  # s without traffic: state bit 13 (and an airborne drone lands)
ALTITUDE_GAIN = 1.5  # 1/s, the hover's altitude hold
HOVER_GAIN = 0.25  # rad of tilt per m/s of body velocity (the hover's velocity damper)
LOW_BATTERY = 0.2  # fraction: state bit 15


_AIRBORNE = (ControlState.TAKING_OFF, ControlState.HOVERING, ControlState.FLYING,
             ControlState.LANDING)


class EmulatedDrone:
    """One drone in one scenario.  Feed it AT commands (:meth:`receive`) with their arrival
    times and :meth:`step` it every ``dt``; read :meth:`navdata_packet`."""

    def __init__(self, scenario: Scenario, seed: int = 0, heliport=None,
                 mechanics: str = "physics"):
        from ...heliport.link import ModelHeliport

        x, y, _ = scenario.start
        self.scenario = sc = replace(scenario, start=(x, y, 0.0))  # on the floor
        self.heliport = heliport if heliport is not None else ModelHeliport()
        self.world = SimWorld(sc, seed, self.heliport, mechanics, floor=True)
        self.dt = self.world.dt
        self.state = ControlState.LANDED
        self.t = 0.0  # s, emulator time (advanced by step)
        self.limits = {"tilt": 0.21, "vz": 0.7, "yaw": 1.75, "altitude": 3.0}  # SI
        self.config: dict[str, str] = {}
        self.demo = False  # navdata_demo (else bootstrap)
        self.navdata_options = 1 << codec.TAG_DEMO  # the options sent in demo mode (mask)
        self.ack = False
        self.emergency = False
        self.battery_offset = 0.0  # injected drain (fraction)
        self._gate = SequenceGate(32)  # the AT sequence numbers (below the last: dropped)
        self.malformed = 0  # commands ignored as malformed (bad arguments)
        self._ref_takeoff = False
        self._takeoff_armed = True  # the take-off bit was off since the last landing
        self._wdg = False  # the com-watchdog bit: a gap seen, no COMWDG since
        self._ref_emergency = False
        self._pcmd: Command | None = None  # the last progressive PCMD, SI
        self._pcmd_t = -math.inf
        self._traffic_t = 0.0  # last AT datagram (s)
        self.navdata_sequence = 0
        self.transitions: list[tuple[float, ControlState]] = [(0.0, self.state)]
        self._hover_altitude: float | None = None
        self.last_command = Command()  # what the firmware applied last (SI)

    # --- commands in ---------------------------------------------------------------------
    def receive(self, commands, t: float) -> None:
        """AT commands (decoded) that arrived at ``t``."""
        self._traffic_t = t
        for c in commands:
            if c.seq <= 1:  # a client (re)starting its numbering
                self._gate.last = c.seq
            elif not self._gate.accept(c.seq):
                continue  # the SDK drops a command numbered below the last (and a stray jump)
            try:
                self._apply(c, t)
            except (ValueError, IndexError, TypeError):  # (CodecError is a ValueError)
                self.malformed += 1
                continue  # a malformed command is ignored, as by the drone

    def _apply(self, c: codec.ATCommand, t: float) -> None:
        a = c.args
        if c.name == "REF":
            bits = int(a[0])
            emergency = bool(bits & codec.REF_EMERGENCY)
            if emergency and not self._ref_emergency:
                self._toggle_emergency()
            self._ref_emergency = emergency
            self._ref_takeoff = bool(bits & codec.REF_TAKEOFF)
            if not self._ref_takeoff:
                self._takeoff_armed = True
        elif c.name == "PCMD":
            flag = int(a[0])
            if flag & 1:
                r, p, g, y = (codec.arg_float(int(v)) for v in a[1:5])
                if not all(math.isfinite(v) for v in (r, p, g, y)):
                    return
                clip = [min(max(v, -1.0), 1.0) for v in (r, p, g, y)]
                lim = self.limits
                pitch, roll, vz, yaw_rate = units.command_from_pcmd(
                    *clip, tilt_max=lim["tilt"], vz_max=lim["vz"], yaw_rate_max=lim["yaw"])
                self._pcmd = Command(float(pitch), float(roll), float(vz), float(yaw_rate))
                self._pcmd_t = t
            else:
                self._pcmd, self._pcmd_t = None, t  # hover
        elif c.name == "CONFIG":
            key, value = str(a[0]), str(a[1])
            self.config[key] = value
            self._configure(key, value)
            self.ack = True
        elif c.name == "CTRL":
            if int(a[0]) == 5:
                self.ack = False
        elif c.name == "COMWDG":
            self._wdg = False

    def _configure(self, key: str, value: str) -> None:
        if key == "general:navdata_demo":
            self.demo = value.upper() == "TRUE"
            return
        if key == "general:navdata_options":
            try:
                self.navdata_options = int(value)
            except ValueError:
                pass  # the firmware keeps its mask
            return
        scale = {"control:euler_angle_max": ("tilt", 1.0, 0.0, 0.52),
                 "control:control_vz_max": ("vz", 1e-3, 0.2, 2.0),
                 "control:control_yaw": ("yaw", 1.0, 0.7, 6.11),
                 "control:altitude_max": ("altitude", 1e-3, 0.5, 100.0)}.get(key)
        if scale is not None:
            name, k, lo, hi = scale
            v = float(value) * k
            if math.isfinite(v):
                self.limits[name] = min(max(v, lo), hi)

    def _toggle_emergency(self) -> None:
        if self.emergency:
            self.emergency = False
        elif self.state in _AIRBORNE:
            self.emergency = True

    # --- time ----------------------------------------------------------------------------
    def _go(self, state: ControlState) -> None:
        if state != self.state:
            self.state = state
            self.transitions.append((self.t, state))

    def step(self) -> None:
        """One plant step of ``dt``: the firmware's state machine, then the world."""
        t, w, st = self.t, self.world, self.state
        airborne = st in _AIRBORNE
        if t - self._traffic_t > COM_WATCHDOG_AFTER:
            self._wdg = True
        if airborne and not self.emergency:
            if not self._ref_takeoff or t - self._traffic_t > COM_LOST_AFTER:
                if st != ControlState.LANDING:
                    self._go(ControlState.LANDING)
            elif st in (ControlState.HOVERING, ControlState.FLYING):
                fresh = self._pcmd is not None and t - self._pcmd_t <= HOVER_AFTER
                self._go(ControlState.FLYING if fresh else ControlState.HOVERING)
        elif st == ControlState.LANDED and self._ref_takeoff and self._takeoff_armed \
                and not self.emergency and t - self._traffic_t <= COM_LOST_AFTER:
            self._takeoff_armed = False
            w.lift_off()
            self._go(ControlState.TAKING_OFF)
        st = self.state
        nav = w.navdata()
        if self.emergency:
            cmd = Command(0.0, 0.0, -self.limits["vz"], 0.0)  # motors cut (see the module)
        elif st == ControlState.TAKING_OFF:
            self._hover_altitude = TAKEOFF_ALTITUDE
            cmd = self._hold(nav, min(TAKEOFF_VZ, ALTITUDE_GAIN * (TAKEOFF_ALTITUDE
                                                                   - nav.altitude)))
            if nav.altitude >= TAKEOFF_ALTITUDE - 0.05:
                self._go(ControlState.HOVERING)
        elif st == ControlState.HOVERING:
            if self._hover_altitude is None:
                self._hover_altitude = nav.altitude
            cmd = self._hold(nav, ALTITUDE_GAIN * (self._hover_altitude - nav.altitude))
        elif st == ControlState.FLYING:
            self._hover_altitude = None  # (a hover holds the altitude it begins at)
            cmd = self._pcmd
            if nav.altitude >= self.limits["altitude"] and cmd.vz > 0:
                cmd = cmd._replace(vz=0.0)
        elif st == ControlState.LANDING:
            cmd = self._hold(nav, -LANDING_SINK)
        else:
            cmd = Command()
        self.last_command = cmd
        if st in _AIRBORNE:
            w.send(cmd)
            if w.on_pad or w.on_floor:
                self._go(ControlState.LANDED)
        else:
            w.send(Command())  # (resting: the world's clock and the robot go on)
        self.t = t + self.dt

    def _hold(self, nav: Navdata, vz: float) -> Command:
        """The firmware's own hover: damp the body velocity, hold the heading."""
        lim = self.limits["tilt"]
        vx, vy = self.world.state.velocity_body
        return Command(max(-lim, min(lim, HOVER_GAIN * -vx)),
                       max(-lim, min(lim, HOVER_GAIN * vy)), vz, 0.0)

    # --- navdata out ---------------------------------------------------------------------
    @property
    def battery(self) -> float:
        return max(0.0, self.world.navdata().battery - self.battery_offset)

    def state_bits(self) -> int:
        t, st = self.t, self.state
        bits = CONTROL_BIT | ALTITUDE_BIT | VIDEO_BIT | CAMERA_BIT
        if st in _AIRBORNE:
            bits |= FLYING_BIT | MOTORS_BIT
        bits |= DEMO_BIT if self.demo else BOOTSTRAP_BIT
        if self.ack:
            bits |= ACK_BIT
        if self._wdg:
            bits |= COM_WATCHDOG_BIT
        if t - self._traffic_t > COM_LOST_AFTER:
            bits |= COM_LOST_BIT
        if self.battery < LOW_BATTERY:
            bits |= BATTERY_LOW_BIT
        if self.emergency:
            bits |= EMERGENCY_BIT
        return bits

    def navdata_packet(self) -> bytes:
        """The next navdata packet: header and checksum in bootstrap mode; in demo mode the
        demo option too, and phys_measures (the accelerometer) if ``general:navdata_options``
        asked for it."""
        self.navdata_sequence += 1
        options = []
        if self.demo:
            nav = self.world.navdata()
            options.append(codec.encode_demo(codec.Demo(
                self.state, self.battery, nav.pitch, nav.roll, nav.yaw, nav.altitude,
                nav.velocity_body, nav.vz, self.navdata_sequence)))
            if self.navdata_options >> codec.TAG_PHYS_MEASURES & 1 and nav.accel_body:
                options.append(codec.encode_phys_measures(nav.accel_body))
        return codec.encode_navdata(self.state_bits(), self.navdata_sequence, options)
