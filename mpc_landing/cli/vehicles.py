"""The vehicles behind the CLI's drone commands: the emulator ``drone emulate`` serves and the
MAVLink vehicle ``fly --mavlink`` connects to, each validated before long work starts."""

from __future__ import annotations

from .common import UsageError


def load_scenario(name: str):
    from ..world.scenario import Scenario, ScenarioError

    try:
        return Scenario.load(name)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def build_emulator(args, emit):
    """The emulator the arguments ask for (started), its world, and its fault switches."""
    from ..world.emulators.base import EmulatorError, EventHeliport

    sc = load_scenario(args.scenario)
    heliport = EventHeliport(emit)
    try:
        if args.mavlink is None:
            from ..world.emulators.drone import EmulatedDrone
            from ..world.emulators.ardrone import DroneEmulator

            drone = EmulatedDrone(sc, args.seed, heliport=heliport)
            em = DroneEmulator(drone, args.address, video=not args.no_video, on_event=emit,
                               seed=args.seed)
            silent = "navdata_silent"
        else:
            from ..world.emulators.autopilot import EmulatedAutopilot
            from ..world.emulators.mavlink import MavlinkEmulator
            from ..protocols.mavlink import MavlinkError, parse_endpoint

            try:
                _, host, port = parse_endpoint(args.mavlink)
                drone = EmulatedAutopilot(sc, args.seed, args.autopilot, heliport=heliport)
                em = MavlinkEmulator(drone, args.address, args.port, (host, port),
                                     video=not args.no_video, on_event=emit, seed=args.seed)
            except (ValueError, MavlinkError) as exc:
                raise UsageError(str(exc)) from None
            silent = "telemetry_silent"
        em.start()
    except EmulatorError as exc:
        raise UsageError(str(exc)) from None
    return sc, drone, em, silent


def host_port(text: str, what: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"{what}: HOST:PORT, got {text!r}")
    return host, int(port)


def mavlink_vehicle(args):
    """The MAVLink vehicle of ``fly --mavlink``, its camera attached (validated first)."""
    from ..links.mavlink.client import MavlinkVehicle
    from ..protocols.mavlink import MavlinkError, parse_endpoint
    from ..vision.camera import AR_DRONE2_BOTTOM
    from ..vision.detect import FiducialDetector
    from ..links.camera import CaptureCamera, H264StreamCamera

    try:
        parse_endpoint(args.mavlink)
    except ValueError as exc:
        raise UsageError(f"--mavlink: {exc}") from None
    if args.camera is None and args.mode == "offboard":
        raise UsageError("--camera: the offboard lander needs the pad camera "
                         "(tcp:HOST:PORT, a device number, a file or a URL)")
    tcp = args.camera.startswith("tcp:") if args.camera else False
    where = host_port(args.camera[4:], "--camera tcp:") if tcp else None
    try:
        drone = MavlinkVehicle(args.mavlink, target_mode=args.mode == "target")
    except MavlinkError as exc:
        raise UsageError(str(exc)) from None
    if args.camera is not None:
        det = FiducialDetector(AR_DRONE2_BOTTOM)
        try:
            cam = H264StreamCamera(*where, det, drone.now, args.video_latency) if tcp else \
                CaptureCamera(args.camera, det, drone.now, args.video_latency)
        except ValueError as exc:
            raise UsageError(f"--camera: {exc}") from None
        drone.attach(cam.start())
    return drone
