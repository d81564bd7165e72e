"""The colour-blob detector on the five failure kinds of issue 13 (found on photographs; here
rendered, seeded, ``N`` frames a kind), each against the same frames without the fault.

    .venv/bin/python benchmarks/detector_faults.py [N] [--seed S]

* ``distractor``: a red or orange disc on the floor beside the pad, the size of a pad disc,
  at 0.7-1.4 m: the rate of fixes whose yaw is more than 20 deg wrong;
* ``edge_ring``: the pad centre 0-25 px inside the image edge at 0.3-0.5 m, the ring cut: the
  rate of centres more than 5 px off;
* ``far``: 2-3 m, all four discs in view, a glare of the ring's colour bled onto its rim,
  defocused (1.6 px) and JPEG-compressed (quality 50): the centre error p95 (px);
* ``cast``: a white-balance cast of +-15 % on red and blue: the detection rate;
* ``logo``: no pad in view, a purple ring-like logo on the floor: the false-fix rate.
Prints one JSON line per kind with the figure, its Wilson interval where it is a rate, and
the clean figure.
"""

import json
import math

import cv2
import numpy as np

from mpc_landing.cli.common import Parser, count, seed
from mpc_landing.stats import wilson_interval
from mpc_landing.units import wrap_angle
from mpc_landing.vision.blob import BlobDetector
from mpc_landing.vision.camera import AR_DRONE2_BOTTOM as CAM, Pose
from mpc_landing.vision.render import RenderSettings, render, true_center_px

SETTINGS = RenderSettings(camera=CAM)


def _pose_with_centre_at(rng, h, u, v, yaw):
    """A level pose at height h whose image shows the pad centre at pixel (u, v)."""
    xn = CAM.pixel_to_normalized(np.array([[u, v]]))[0]
    # optical axes of a level camera: image right = -y_body, image down = -x_body
    bx, by = -xn[1] * h, -xn[0] * h  # pad in the body frame
    c, s = math.cos(yaw), math.sin(yaw)
    return Pose(-(c * bx - s * by), -(s * bx + c * by), h, 0.0, 0.0, yaw)


def _frame(kind, rng):
    yaw = rng.uniform(-math.pi, math.pi)
    if kind == "distractor":
        h = rng.uniform(0.7, 1.4)
        pose = Pose(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), h, 0.0, 0.0, yaw)
    elif kind == "edge_ring":
        h = rng.uniform(0.3, 0.5)
        side = rng.integers(4)
        d = rng.uniform(0, 25)
        u, v = rng.uniform(60, CAM.width - 60), rng.uniform(60, CAM.height - 60)
        u, v = ((d, v), (CAM.width - 1 - d, v), (u, d), (u, CAM.height - 1 - d))[side]
        pose = _pose_with_centre_at(rng, h, u, v, yaw)
    elif kind == "far":
        h = rng.uniform(2.0, 3.0)
        pose = Pose(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), h, 0.0, 0.0, yaw)
    elif kind == "cast":
        h = rng.uniform(0.8, 2.5)
        pose = Pose(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), h, 0.0, 0.0, yaw)
    else:  # logo: the pad far out of view
        h = rng.uniform(0.8, 2.0)
        pose = Pose(5.0, 5.0, h, 0.0, 0.0, yaw)
    img = render(pose, SETTINGS, noise_std=2.0, rng=rng)
    return pose, img


def _fault(kind, img, pose, rng):
    img = img.copy()
    scale = CAM.fx / pose.z  # px per m on the pad's plane
    if kind == "distractor":
        c = true_center_px(pose, CAM)
        r_disc = 0.045 * scale
        for _ in range(50):  # beside the pad (outside its 0.7 m square), inside the image
            a, d = rng.uniform(0, 2 * math.pi), rng.uniform(0.55, 0.9) * scale
            p = c + d * np.array([math.cos(a), math.sin(a)])
            if r_disc < p[0] < CAM.width - r_disc and r_disc < p[1] < CAM.height - r_disc:
                colour = (30, 30, 210) if rng.random() < 0.5 else (20, 110, 235)  # red/orange
                cv2.circle(img, (int(p[0]), int(p[1])), max(int(r_disc), 2), colour, -1,
                           cv2.LINE_AA)
                break
    elif kind == "far":  # a photograph's softness (defocus, JPEG) and a glare on the ring
        c = true_center_px(pose, CAM)
        r_ring = 0.05 * scale
        a = rng.uniform(0, 2 * math.pi)
        g = c + 1.1 * r_ring * np.array([math.cos(a), math.sin(a)])
        cv2.circle(img, (int(round(g[0])), int(round(g[1]))), max(int(0.45 * r_ring), 2),
                   (190, 40, 190), -1, cv2.LINE_AA)  # the ring's colour, bled outwards
        img = cv2.GaussianBlur(img, (0, 0), 1.6)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 50])
        img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    elif kind == "cast":
        g = 1.0 + rng.choice((-0.15, 0.15))
        img = img.astype(float)
        img[..., 2] *= g  # red
        img[..., 0] /= g  # blue
        img = np.clip(img, 0, 255).astype(np.uint8)
    elif kind == "logo":
        c = (int(rng.uniform(80, CAM.width - 80)), int(rng.uniform(80, CAM.height - 80)))
        r = int(rng.uniform(0.05, 0.12) * scale) + 6
        cv2.circle(img, c, r, (160, 40, 150), -1, cv2.LINE_AA)  # purple
        cv2.circle(img, c, int(0.55 * r), (235, 235, 235), -1, cv2.LINE_AA)  # white centre
        cv2.putText(img, "LOGO", (c[0] - r // 2, c[1] + 4), cv2.FONT_HERSHEY_SIMPLEX,
                    max(r / 60, 0.3), (160, 40, 150), 1, cv2.LINE_AA)
    return img


def _score(kind, fixes, poses):
    if kind == "distractor":
        bad = [f is not None and f.yaw is not None and
               abs(math.degrees(wrap_angle(f.yaw - wrap_angle(-p.yaw)))) > 20
               for f, p in zip(fixes, poses)]
        n = sum(f is not None and f.yaw is not None for f in fixes)
        return {"yaw_over_20deg": sum(bad), "of": n}
    if kind in ("edge_ring", "far"):
        err = [float(np.hypot(*(np.asarray(f.center_px) - true_center_px(p, CAM))))
               for f, p in zip(fixes, poses) if f is not None]
        out = {"found": len(err), "of": len(fixes)}
        if kind == "edge_ring":
            out.update(off_over_5px=sum(e > 5 for e in err))
        else:
            out.update(p95_px=round(float(np.percentile(err, 95)), 2) if err else None)
        return out
    if kind == "cast":
        return {"found": sum(f is not None for f in fixes), "of": len(fixes)}
    return {"false_fixes": sum(f is not None for f in fixes), "of": len(fixes)}


def _rate(k, n):
    lo, hi = wilson_interval(k, n) if n else (math.nan, math.nan)
    return [round(k / n, 4) if n else None, round(lo, 4), round(hi, 4)]


def main() -> None:
    ap = Parser(prog="detector_faults", description=__doc__.splitlines()[0])
    ap.add_argument("n", type=count(1, 10**6), nargs="?", default=100)
    ap.add_argument("--seed", type=seed, default=0)
    args = ap.parse_args()
    for i, kind in enumerate(("distractor", "edge_ring", "far", "cast", "logo")):
        rng = np.random.default_rng([args.seed, i])
        poses, clean, faulty = [], [], []
        for _ in range(args.n):
            pose, img = _frame(kind, rng)
            poses.append(pose)
            clean.append(BlobDetector(CAM).detect(img))
            faulty.append(BlobDetector(CAM).detect(_fault(kind, img, pose, rng)))
        row = {"kind": kind, "frames": args.n, "fault": _score(kind, faulty, poses),
               "clean": _score(kind, clean, poses)}
        for part in ("fault", "clean"):
            r = row[part]
            key = next((k for k in ("yaw_over_20deg", "off_over_5px", "false_fixes")
                        if k in r), None)
            if key is not None:
                r["rate_wilson95"] = _rate(r[key], r["of"] if key != "off_over_5px"
                                           else r["found"])
            elif kind == "cast":
                r["rate_wilson95"] = _rate(r["found"], r["of"])
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
