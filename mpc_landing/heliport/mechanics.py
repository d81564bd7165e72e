"""Physics of centering (MuJoCo): the hull pushed to the pad's centre by four flaps.

Model (pad frame, z up, SI):

* the base: a static plywood square of side ``base`` (8 mm thick), top at z = 0;
* four flaps of ``flap_length`` x ``base`` (3 mm plywood) hinged on the base's edges; a flap
  lies at ``open_angle`` above horizontal when open (600 us) and stands vertical when closed
  (2400 us); each hinge is a position servo following the commanded angle, with the servo's
  torque limit ``servo_torque`` (HS-485HB, ~5 kg cm at 5 V, through the rod) and damping;
* the drone: a 530 mm square hull (thesis Sect. 5.1), ``hull_height`` tall, 420 g, sliding
  with friction ``friction_base`` on the base and ``friction_flap`` on the flaps.

The flaps follow the *firmware's own* commands: :class:`~mpc_landing.heliport.emulator.
FirmwareModel` is sent ``C`` from the open state and its pulse widths, 20 ms frame by frame,
drive the servos (so the Fig. 21 sequence and its speed come from the firmware).

A centering succeeds when, after the sequence, the hull lies flat on the base with its centre
within ``tolerance`` of the pad centre and its edges aligned with the flaps within
``yaw_tolerance`` (modulo 90 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..units import fold_quarter
from .emulator import FirmwareModel
from .protocol import PULSE_MAX_US, PULSE_MIN_US

HULL_SIDE = 0.530  # m, thesis Sect. 5.1
# m/s^2: the centering physics' gravity, the value its working space (Table 2) was computed
# with.  Not units.STANDARD_GRAVITY on purpose: with 9.80665 the 30 deg centering of the
# thesis sequence tips to the other side of a contact bifurcation (127 mm against 273 mm,
# tests/test_mechanics.py), a sensitivity of the contact model, not of g.
MUJOCO_GRAVITY = 9.81
HULL_MASS = 0.42  # kg, AR.Drone with the indoor hull


@dataclass(frozen=True)
class MechanicsParams:
    """Geometry and physics of the heliport (the thesis gives only the hull and the servo)."""

    # Calibrated to Table 2 with study.calibrate: 120 uniform trials, then local searches
    # (+-15 %, +-12 %) around the best; the largest error over the four yaw bins is 6.4 %.
    # Kept at full precision: the success region's edge is ragged at 30 deg, and rounding
    # these to four digits moves that bin from 267 to 122 mm (see the issue note).
    base: float = 0.5600568060240078  # m, side of the base (hinge to hinge)
    flap_length: float = 0.2027729823437759  # m, hinge to tip
    open_angle: float = 0.2446688225643726  # rad (14.0 deg) above horizontal when open ("nearly flat")
    servo_torque: float = 0.7266521302852331  # N m, at the hinge
    servo_kp: float = 20.0  # N m / rad
    servo_damping: float = 0.05  # N m s / rad
    friction_base: float = 0.531980916831197  # hull on the painted plywood base
    friction_flap: float = 0.4260446226833065  # hull on the flaps
    hull_height: float = 0.08  # m, of the collision box
    tolerance: float = 0.03  # m, success: centre within this of the pad centre
    yaw_tolerance: float = math.radians(6.0)  # rad, and edges aligned to this
    timestep: float = 0.002  # s

    def __post_init__(self):
        if not self.base > HULL_SIDE:
            raise ValueError(f"base must exceed the hull ({HULL_SIDE} m), got {self.base}")
        for name in ("flap_length", "servo_torque", "servo_kp", "hull_height", "tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class CenteringResult:
    success: bool
    final: tuple[float, float, float]  # x (m), y (m), yaw (rad) of the hull
    duration: float  # s, until the flaps had closed and the hull came to rest
    tilt: float  # rad, hull tilt at the end (jammed on a flap if large)


def _mjcf(p: MechanicsParams) -> str:
    h = p.base / 2
    t = 0.003  # flap thickness
    flaps = []
    # (name, hinge position, axis, direction the open flap extends)
    for name, pos, axis, out in (("f1", (h, 0), (0, -1, 0), (1, 0)),
                                 ("f2", (0, h), (1, 0, 0), (0, 1)),
                                 ("f3", (-h, 0), (0, 1, 0), (-1, 0)),
                                 ("f4", (0, -h), (-1, 0, 0), (0, -1))):
        cx, cy = out[0] * p.flap_length / 2, out[1] * p.flap_length / 2
        sx = p.flap_length / 2 if out[0] else h
        sy = p.flap_length / 2 if out[1] else h
        flaps.append(f"""
    <body name="{name}" pos="{pos[0]} {pos[1]} 0">
      <joint name="{name}" type="hinge" axis="{axis[0]} {axis[1]} {axis[2]}"
             range="-0.2 1.8" damping="{p.servo_damping}" armature="0.002"/>
      <geom type="box" pos="{cx} {cy} {-t / 2}" size="{sx} {sy} {t / 2}" mass="0.15"
            friction="{p.friction_flap} 0.005 0.0001" contype="2" conaffinity="1"/>
    </body>""")
    acts = "\n".join(
        f'    <position joint="f{i}" kp="{p.servo_kp}" forcerange="-{p.servo_torque} '
        f'{p.servo_torque}" ctrlrange="-0.2 1.8"/>' for i in range(1, 5))
    s = HULL_SIDE / 2
    hz = p.hull_height / 2
    return f"""
<mujoco model="heliport">
  <compiler angle="radian"/>
  <option timestep="{p.timestep}" gravity="0 0 -{MUJOCO_GRAVITY}" integrator="implicitfast"/>
  <worldbody>
    <geom name="base" type="box" pos="0 0 -0.004" size="{h} {h} 0.004"
          friction="{p.friction_base} 0.005 0.0001" contype="2" conaffinity="1"/>
    <geom name="floor" type="plane" pos="0 0 -0.40" size="3 3 0.1" contype="2" conaffinity="1"/>
    {''.join(flaps)}
    <body name="hull" pos="0 0 {hz + 0.001}">
      <freejoint name="hull"/>
      <geom type="box" size="{s} {s} {hz}" mass="{HULL_MASS}" contype="1" conaffinity="2"
            friction="{p.friction_base} 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator>
{acts}
  </actuator>
</mujoco>"""


def mujoco_module():
    """MuJoCo without its OpenGL probe: by default ``import mujoco`` imports glfw, which
    starts a Python subprocess to read the library's version; that child shares the
    terminal's process group and stderr, so a Ctrl-C or a terminated pool worker printed its
    traceback.  Nothing here renders with MuJoCo (``MUJOCO_GL=disable``, unless set)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "disable")
    import mujoco

    return mujoco


@lru_cache(maxsize=16)
def _model(p: MechanicsParams):
    mujoco = mujoco_module()
    return mujoco.MjModel.from_xml_string(_mjcf(p))


def _angle(p: MechanicsParams, wp: float) -> float:
    """Commanded flap angle (rad, 0 flat, pi/2 vertical) for a pulse width (us)."""
    frac = (wp - PULSE_MIN_US) / (PULSE_MAX_US - PULSE_MIN_US)
    return p.open_angle + frac * (math.pi / 2 - p.open_angle)


def _yaw_of(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@lru_cache(maxsize=16)
def _closing(p: MechanicsParams, sequence: bytes) -> tuple[float, tuple[tuple[float, ...], ...]]:
    """The servo commands of ``sequence`` sent from the open state: the open angle and one
    tuple of four flap angles (rad) per 20 ms frame until the firmware is idle.  The model
    firmware here has no feedback from the hull (the mechanics stop a flap, not the pulses),
    so the schedule is the same for every touchdown: computed once."""
    fw = FirmwareModel()
    fw.write(b"O")
    fw.settle()
    open_a = _angle(p, PULSE_MIN_US)
    fw.write(sequence)
    frames = []
    while fw.status == "B" and len(frames) < 1000:
        fw.advance(0.02)
        frames.append(tuple(_angle(p, w) for w in fw.pulse_widths))
    return open_a, tuple(frames)


def centre(x: float, y: float, yaw: float, params: MechanicsParams = MechanicsParams(),
           settle: float = 0.8, sequence: bytes = b"C",
           rest_speed: float | None = 1e-6) -> CenteringResult:
    """Put the hull down at (x, y, yaw) on the open pad, run the firmware's closing, and
    report where it ends up.

    After the closing the hull settles for up to ``settle`` s; it ends sooner once every
    velocity of the hull (m/s, rad/s) is below ``rest_speed`` (None: the whole ``settle``).
    A hull at rest stays where it is (the flaps pressing on it chatter, it does not move:
    on Table 2's 639 centerings the end moved by <= 3e-8 m), and the settle was a sixth of
    the steps."""
    mujoco = mujoco_module()

    p = params
    model = _model(p)
    data = mujoco.MjData(model)
    hz = p.hull_height / 2
    # hull resting on the base/open flaps: start slightly above, let it settle
    data.qpos[4:7] = (x, y, hz + 0.02)
    data.qpos[7:11] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    # joints: f1..f4 at qpos[0:4] (declared before the hull's freejoint)
    open_a, frames = _closing(p, sequence)
    data.qpos[0:4] = open_a
    data.ctrl[:] = open_a
    steps_frame = int(round(0.02 / p.timestep))
    mujoco.mj_step(model, data, nstep=int(0.3 / p.timestep))  # it lands, settles on the open pad
    for angles in frames:  # the firmware's closing, frame by frame
        data.ctrl[:] = angles
        mujoco.mj_step(model, data, nstep=steps_frame)
    t = 0.02 * len(frames)
    n_settle, done = int(settle / p.timestep), 0
    chunk = n_settle if rest_speed is None else steps_frame
    while done < n_settle:  # (hull's qvel: 6 of the freejoint after the four hinges)
        n = min(chunk, n_settle - done)
        mujoco.mj_step(model, data, nstep=n)
        done += n
        if rest_speed is not None and max(abs(v) for v in data.qvel[4:10]) < rest_speed:
            break
    hx, hy, hzz = data.qpos[4:7]
    q = data.qpos[7:11]
    yaw_f = _yaw_of(q)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    tilt = math.acos(max(-1.0, min(1.0, R[8])))
    ok = (math.hypot(hx, hy) <= p.tolerance and abs(fold_quarter(yaw_f)) <= p.yaw_tolerance
          and tilt < math.radians(3.0) and abs(hzz - hz) < 0.01)
    return CenteringResult(bool(ok), (float(hx), float(hy), float(yaw_f)),
                           t + done * p.timestep, float(tilt))


def working_space(yaw: float, params: MechanicsParams = MechanicsParams(),
                  d_max: float = 0.30, tol: float = 0.004, grid: int = 5,
                  sequence: bytes = b"C") -> float:
    """Side (m) of the largest centred square of touchdown points (hull centre) from which
    centering succeeds at this yaw at the first attempt: every point of a ``grid`` x
    ``grid`` lattice over the square must succeed; bisected to ``tol``.

    The bisection tries the lattice's boundary only (it fails first: farthest from the
    centre); the square it ends on is then checked whole, and should an inner point fail
    there, the bisection is redone on whole lattices (the definition above)."""
    memo: dict = {}

    def centred(px, py):
        if (px, py) not in memo:
            memo[px, py] = centre(px, py, yaw, params, sequence=sequence).success
        return memo[px, py]

    def lattice(d, inner):
        g = np.linspace(-d, d, grid)
        pts = [(px, py) for px in g for py in g]
        return sorted(pts, key=lambda q: -max(map(abs, q))) if inner else \
            [q for q in pts if max(map(abs, q)) >= d]

    def side(inner):
        lo, hi = 0.0, d_max
        if not all(centred(*q) for q in lattice(lo, inner)):
            return 0.0
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if all(centred(*q) for q in lattice(mid, inner)) else (lo, mid)
        return lo

    lo = side(inner=False)
    if not all(centred(*q) for q in lattice(lo, inner=True)):
        lo = side(inner=True)
    return 2.0 * lo
