"""Both detectors on the real-photograph set (mpc_landing/vision/photos.py): per frame kind,
the pad found (with its Wilson interval), the centre error's p95 and max (px), and the yaws
within 5 deg; fresh detectors on every frame (the frames are unrelated).

    .venv/bin/python benchmarks/photo_set.py [N] [--seed S] [--save FILE.npz]

N frames of the full, close and pad-free kinds, N/2 of each clutter kind (default 150, the
test's set with --seed 31).  --save writes the frames and their truth (for another tree's
detectors).
"""

import math

import numpy as np

from mpc_landing.cli.common import Parser, count, seed
from mpc_landing.stats import wilson_interval
from mpc_landing.vision import photos
from mpc_landing.vision.detect import DETECTORS


def main() -> None:
    ap = Parser(prog="photo_set", description=__doc__.splitlines()[0])
    ap.add_argument("n", type=count(2, 10**5), nargs="?", default=150)
    ap.add_argument("--seed", type=seed, default=31)
    ap.add_argument("--save", default=None)
    args = ap.parse_args()
    n = args.n
    frames = photos.photo_set({"full": n, "close": n, "none": n, "clutter": n // 2,
                               "clutter_pad": n // 2}, seed=args.seed)
    if args.save:
        np.savez_compressed(args.save, images=np.stack([f.image for f in frames]),
                            kinds=np.array([f.kind for f in frames]),
                            centre=np.array([f.centre_px if f.pad_in_view else (math.nan,) * 2
                                             for f in frames]),
                            yaw=np.array([math.nan if f.yaw is None else f.yaw
                                          for f in frames]))
    print(f"{'detector':<9} {'kind':<12} {'found':>9} {'95 % interval':>15} {'p95 px':>7} "
          f"{'max px':>7} {'yaw <= 5 deg':>13}")
    for name, D in DETECTORS.items():
        for kind, r in photos.score(frames, D).items():
            lo, hi = wilson_interval(r["fixes"], r["frames"])
            line = (f"{name:<9} {kind:<12} {r['fixes']:>4}/{r['frames']:<4} "
                    f"{100 * lo:6.1f}-{100 * hi:5.1f} %")
            if "p95_px" in r:
                line += (f" {r['p95_px']:7.2f} {r['max_px']:7.2f} "
                         f"{r['yaw_within_5deg']:>6}/{r['with_yaw']:<6}")
            print(line)


if __name__ == "__main__":
    main()
