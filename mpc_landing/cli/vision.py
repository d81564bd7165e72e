"""Bottom-camera images and pad detection."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .common import (Stages, UsageError, _emit, _floats, count, image_out, number,
                     readable_file, seed)


def _pose(text: str):
    from ..vision.camera import Pose

    x, y, z, yaw = _floats(text, "--pose", 4)
    if not (abs(x) <= 10.0 and abs(y) <= 10.0):
        raise UsageError(f"--pose: x, y = {x}, {y} m: the pad is out of the camera's view "
                         f"beyond 10 m")
    if not abs(yaw) <= 2 * math.pi:
        raise UsageError(f"--pose: yaw = {yaw} rad: give it within +-2 pi")
    if not 0.05 <= z <= 10.0:
        raise UsageError(f"--pose: height z = {z} m is outside the camera's reach "
                         "(0.05 .. 10 m above the pad)")
    return Pose(x, y, z, 0.0, 0.0, yaw)


def _camera(name: str):
    from ..vision.camera import CAMERAS

    if name not in CAMERAS:
        raise UsageError(f"--camera: unknown camera {name!r} (one of {', '.join(CAMERAS)})")
    return CAMERAS[name]


def cmd_vision_render(args) -> int:
    import cv2

    from ..vision.render import Lighting, RenderSettings, render, true_center_px

    pose = _pose(args.pose)
    cam = _camera(args.camera)
    img = render(pose, RenderSettings(camera=cam), lighting=Lighting(gain=args.gain),
                 noise_std=args.noise, rng=np.random.default_rng(args.seed))
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"--out: folder {out.parent} does not exist")
    if not cv2.imwrite(str(out), img):
        raise UsageError(f"--out: cannot write an image to {out} (use .png or .jpg)")
    c = true_center_px(pose, cam)
    _emit({"out": str(out), "center_px": [float(v) for v in c]}, args.json,
          [f"wrote {out} ({cam.width}x{cam.height}); pad centre at pixel "
           f"({c[0]:.2f}, {c[1]:.2f})"])
    return 0


def cmd_vision_detect(args) -> int:
    import cv2

    from ..vision.detect import DETECTORS

    path = Path(args.image)
    if not path.is_file():
        raise UsageError(f"IMAGE: {path} not found")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise UsageError(f"IMAGE: {path} is not a readable image")
    cam = _camera(args.camera)
    result = {"found": False, "center_px": None, "yaw_rad": None, "markers": []}
    lines = []
    names = list(DETECTORS) if args.detector == "both" else [args.detector]
    for name in names:
        try:
            fix = DETECTORS[name](cam).detect(img)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if fix is None:
            lines.append(f"{name}: no pad")
            continue
        lines.append(f"{name}: centre ({fix.center_px[0]:.2f}, {fix.center_px[1]:.2f}) px, "
                     f"pad yaw {'-' if fix.yaw is None else f'{fix.yaw:.4f} rad'}, markers "
                     f"{', '.join(fix.markers)}")
        if not result["found"]:
            result = fix.to_dict()
        result.setdefault("detections", {})[name] = fix.to_dict()
    if any(" rad, " in ln for ln in lines):
        lines.append("(pad yaw: the pad's yaw relative to the drone, pad yaw - drone yaw, "
                     "REP-103, counter-clockwise seen from above: a drone at yaw +0.3 over a "
                     "pad at 0, as `vision render --pose x,y,z,0.3` draws, sees -0.3)")
    _emit(result, args.json, lines)
    return 0


def cmd_vision_calibrate(args) -> int:
    from ..vision.fixmodel import calibrate

    Stages(not args.json)(f"rendering {args.frames} frames per height and detecting the pad")
    out = calibrate(args.detector, args.frames, seed=args.seed)
    lines = [f"{args.detector}: {args.frames} rendered frames per height (seed {args.seed})",
             "  height m  detected  rms px  p99 px  outliers"]
    lines += [f"  {r['height_m']:8.2f}  {r['detection_rate']:8.2f}  {r['rms_px']:6.2f}  "
              f"{r['p99_px']:6.2f}  {r['outlier_rate']:8.3f}" for r in out["heights"]]
    lines.append(f"  sigma_px(h) = {out['sigma_px_a']:.3f} + {out['sigma_px_b']:.3f} h")
    _emit(out, args.json, lines)
    return 0


def add_parsers(sub) -> None:
    vis = sub.add_parser("vision", help="bottom-camera images and pad detection")
    vsub = vis.add_subparsers(dest="what", required=True)
    vr = vsub.add_parser("render", help="render a synthetic bottom-camera image")
    vr.add_argument("--pose", required=True, help="x,y,z,yaw of the drone over the pad (m, rad)")
    vr.add_argument("--out", type=image_out, required=True, help="the image file to write")
    vr.add_argument("--camera", default="ardrone2-bottom", help="the camera model's name")
    vr.add_argument("--gain", type=number(0.0, 10.0), default=1.0, help="lighting gain")
    vr.add_argument("--noise", type=number(0.0, 255.0, low_open=False), default=0.0,
                    help="sensor noise, grey levels")
    vr.add_argument("--seed", type=seed, default=0, help="the noise's seed")
    vr.add_argument("--json", action="store_true")
    vr.set_defaults(func=cmd_vision_render)
    vd = vsub.add_parser("detect", help="find the pad in an image: its centre (px) and its "
                         "yaw relative to the drone (rad, pad yaw - drone yaw)")
    vd.add_argument("image", type=readable_file, help="a bottom-camera image (PNG, JPEG)")
    vd.add_argument("--detector", choices=("fiducial", "blob", "both"), default="both",
                    help="the ArUco fiducial detector, the coloured-blob detector, or both")
    vd.add_argument("--camera", default="ardrone2-bottom", help="the camera model's name")
    vd.add_argument("--json", action="store_true")
    vd.set_defaults(func=cmd_vision_detect)
    vc = vsub.add_parser("calibrate", help="fit the fast camera model on rendered frames")
    vc.add_argument("--detector", choices=("fiducial", "blob"), default="fiducial",
                    help="the detector whose errors are fitted")
    vc.add_argument("--frames", type=count(1, 10**4), default=40, help="frames per height")
    vc.add_argument("--seed", type=seed, default=0, help="the rendering's seed")
    vc.add_argument("--json", action="store_true")
    vc.set_defaults(func=cmd_vision_calibrate)

