"""What a trial asks of a PX4 or ArduPilot autopilot: the parameters it sets and the numbers
of the modes it switches to (``docs/mavlink.md``)."""

from __future__ import annotations

import math

from ...messages import Limits

# (main mode, sub mode) for PX4, the mode number for ArduPilot Copter
PX4_MODES = {"hold": (4, 3), "offboard": (6, 0), "land": (4, 6), "precland": (4, 9)}
ARDUPILOT_MODES = {"hold": 5, "offboard": 20, "land": 9, "guided": 4}


# m: in target mode the precision landing sinks only this close to the target (PX4
# PLD_HACC_RAD, ArduPilot PLND_XY_DIST_MAX; both default to 0.2 m, the edge of the hull's
# working space at 0 deg, 0.197 m): half of that space, so that it lands where the flaps centre
PRECLAND_RADIUS = 0.1
# m, PX4: its precision landing descends once within PLD_HACC_RAD on each axis for 2 s, and
# then follows the target down (ArduPilot's PLND_XY_DIST_MAX holds the descent all the way
# down): its default, as PX4 1.17 SIH's position hold wandered +-0.1-0.3 m over the truth
PX4_PRECLAND_RADIUS = 0.2
PX4_SEARCH_ALTITUDE = 2.2  # m (the lander's own target-mode search flies at 2.2 m)


def autopilot_params(autopilot: str, limits: Limits, target_mode: bool) -> dict:
    """The parameters a trial sets: the limits, the failsafes that mirror the AR.Drone link's
    stops (setpoints lost 0.25 s -> hold; companion link lost 2 s -> land), and in target mode
    precision landing on a moving target.  PX4 gets no ceiling: 1.17 has no ``LNDMC_ALT_MAX``,
    and its geofence's ``GF_MAX_VER_DIST`` = 3 m failed a SIH take-off at 1 m ("exceeding
    maximum altitude above Home"); the trial's own ``max_height`` stop is the ceiling there."""
    if autopilot == "px4":
        p = {"MPC_TILTMAX_AIR": math.degrees(limits.tilt_max), "MPC_Z_VEL_MAX_UP": limits.vz_max,
             "MPC_Z_VEL_MAX_DN": limits.vz_max,
             "MPC_YAWRAUTO_MAX": math.degrees(limits.yaw_rate_max),
             "COM_OF_LOSS_T": 0.25,
             "COM_OBL_RC_ACT": 5.0, "COM_DL_LOSS_T": 2.0, "NAV_DLL_ACT": 3.0}
        if target_mode:
            p["LTEST_MODE"] = 1.0  # the landing target moves
            p["PLD_HACC_RAD"] = PX4_PRECLAND_RADIUS
            # its search climbs to this above home (default 10 m: the trial's ceiling)
            p["PLD_SRCH_ALT"] = PX4_SEARCH_ALTITUDE
        return p
    # (WPNAV_SPEED_UP / _DN, cm/s: the climb rate the attitude target's thrust field spans)
    p = {"ANGLE_MAX": 100.0 * math.degrees(limits.tilt_max),
         "WPNAV_SPEED_UP": 100.0 * limits.vz_max,
         "WPNAV_SPEED_DN": 100.0 * limits.vz_max, "FENCE_ALT_MAX": limits.altitude_max,
         "GUID_TIMEOUT": 0.25, "FS_GCS_ENABLE": 5.0, "FS_GCS_TIMEOUT": 2.0}
    if target_mode:
        p.update({"PLND_ENABLED": 1.0, "PLND_TYPE": 1.0, "PLND_OPTIONS": 1.0,
                  "PLND_XY_DIST_MAX": PRECLAND_RADIUS})
    return p
