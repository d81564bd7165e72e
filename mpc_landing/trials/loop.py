"""The landing loop: the lander, a vehicle, a camera and a heliport link, joined the same way
whether they are simulated or live (DESIGN.md, data flow).

Per control period ``dt`` (33 ms)::

    sensors  = navdata, the camera fixes that arrived, the heliport's last replies
    decision = lander.step(t, sensors)        (estimator, sequencer, controller)
    replies  = the heliport's answer to decision.heliport
    vehicle.send(decision.command)

Live, ``clock`` paces the steps on the wall (or the autopilot's) clock and ``guard`` applies the
safety stops (:mod:`.live`); simulated, :func:`~.simulated.run_landing` builds the world.  In
target mode (``LanderSettings.mode``) the command is a
:class:`~mpc_landing.messages.TargetSetpoint`: the autopilot flies, the loop is the same.
"""

from __future__ import annotations

from ..heliport.link import serve
from ..messages import HeliportReplies, Sensors
from ..onboard.lander import Lander


def fly(lander: Lander, vehicle, camera, heliport, dt: float, steps: int, log=None,
        robot=None, clock=None, guard=None) -> None:
    """Fly ``lander`` for at most ``steps`` periods of ``dt`` s, or until it is done or the
    vehicle reports a fault.  ``log(t, sensors, decision)`` sees every step;
    ``robot.messages(t)``, if given, is the ground robot's odometry link.  Live, ``clock.tick(k)``
    waits for step ``k`` and returns its time (else ``t = k dt``), and ``guard(t, sensors,
    decision)`` returns the command to send or None to end the flight (the safety stops)."""
    replies = HeliportReplies()
    for k in range(steps):
        t = k * dt if clock is None else clock.tick(k)
        odometry = robot.messages(t) if robot is not None else ()
        sensors = Sensors(t, vehicle.navdata(), camera.fixes(t), odometry, replies)
        decision = lander.step(t, sensors)
        command = decision.command
        done = lander.done  # (only step and abort change it)
        if not done:
            if guard is not None:
                command = guard(t, sensors, decision)
                if command is None:
                    if log is not None:
                        log(t, sensors, decision)
                    break
            vehicle.send(command)  # (first: the heliport's serial I/O must not delay it)
        heliport.advance(dt)
        replies = serve(heliport, decision.heliport, replies)
        if log is not None:
            log(t, sensors, decision)
        if done:
            break
        if vehicle.fault is not None:
            lander.abort(t, vehicle.fault)
            break
