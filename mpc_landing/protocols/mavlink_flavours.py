"""What differs between the emulated autopilots (PX4, ArduPilot): their ids, the numbers of
their modes, their parameters and defaults, and the MAVLink enums the emulation answers with
(common.xml)."""

from __future__ import annotations

import math
from dataclasses import dataclass

# SET_ATTITUDE_TARGET type_mask bits
IGNORE_ROLL_RATE, IGNORE_PITCH_RATE, IGNORE_YAW_RATE = 1, 2, 4
IGNORE_THRUST, IGNORE_ATTITUDE = 64, 128

# MAVLink enums used here (common.xml)
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED = 3
MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_FRD = 1, 8, 12
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4
MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_FLIGHT_TERMINATION = 3, 4, 8


@dataclass(frozen=True)
class Flavour:
    """What differs between the autopilots: ids, the modes' numbers, the parameters."""

    name: str
    autopilot: int  # HEARTBEAT.autopilot (MAV_AUTOPILOT)
    modes: dict  # our mode -> HEARTBEAT.custom_mode
    params: dict  # name -> default value
    # our names for the parameters the emulation reads
    tilt: str
    tilt_scale: float  # parameter units per rad
    setpoint_timeout: str
    link_timeout: str
    link_action: str  # its value that lands
    link_lands: float
    precland: str  # a non-zero value enables precision landing
    hover_thrust: str
    yaw_rate: str  # the autopilot's own yaw rate limit (deg/s; ArduPilot cdeg/s)
    moving: str  # the parameter whose bit ``moving_bit`` says the landing target moves
    moving_bit: int


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode: the main mode in bits 16-23, the sub mode in 24-31."""
    return (main << 16) | (sub << 24)


PX4 = Flavour(
    "px4", 12,
    {"manual": px4_mode(1), "hold": px4_mode(4, 3), "takeoff": px4_mode(4, 2),
     "land": px4_mode(4, 6), "precland": px4_mode(4, 9), "offboard": px4_mode(6)},
    {"MPC_TILTMAX_AIR": 45.0, "MPC_THR_HOVER": 0.5, "COM_OF_LOSS_T": 1.0,
     "COM_OBL_RC_ACT": 0.0, "COM_DL_LOSS_T": 10.0, "NAV_DLL_ACT": 0.0, "MPC_Z_VEL_MAX_UP": 3.0,
     "MPC_Z_VEL_MAX_DN": 1.5, "MPC_LAND_SPEED": 0.7, "MPC_YAWRAUTO_MAX": 45.0,
     "MIS_TAKEOFF_ALT": 2.5, "LTEST_MODE": 0.0, "PLD_HACC_RAD": 0.2,
     "PLD_SRCH_ALT": 10.0, "COM_DISARM_LAND": 2.0},
    "MPC_TILTMAX_AIR", math.degrees(1.0), "COM_OF_LOSS_T", "COM_DL_LOSS_T", "NAV_DLL_ACT", 3.0,
    "", "MPC_THR_HOVER", "MPC_YAWRAUTO_MAX", "LTEST_MODE", 1)

ARDUPILOT = Flavour(
    "ardupilot", 3,
    {"manual": 0, "hold": 5, "guided": 4, "land": 9, "offboard": 20},
    {"ANGLE_MAX": 3000.0, "MOT_THST_HOVER": 0.35, "GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0.0,
     "FS_GCS_TIMEOUT": 5.0, "WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 150.0,
     "GUID_OPTIONS": 0.0, "LAND_SPEED": 50.0,
     "FENCE_ALT_MAX": 100.0, "PLND_ENABLED": 0.0, "PLND_TYPE": 0.0, "PLND_OPTIONS": 0.0,
     "PLND_XY_DIST_MAX": 0.0, "ATC_SLEW_YAW": 6000.0},
    "ANGLE_MAX", 100.0 * math.degrees(1.0), "GUID_TIMEOUT", "FS_GCS_TIMEOUT", "FS_GCS_ENABLE",
    5.0, "PLND_ENABLED", "MOT_THST_HOVER", "ATC_SLEW_YAW", "PLND_OPTIONS", 1)

FLAVOURS = {"px4": PX4, "ardupilot": ARDUPILOT}
# ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust is a thrust (else a climb rate)
GUID_OPTIONS_THRUST = 8
# ArduPilot flies its take-off in GUIDED and a precision landing in LAND
ALIASES = {"ardupilot": {"takeoff": "guided", "precland": "land"}}
