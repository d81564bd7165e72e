"""Studies on the centering physics: Table 2 (working space), Tables 5-6 and 3 (precision),
Fig. 25 (the map), the calibration of the unknown dimensions, and a fast surrogate.

Tables 5-6 (``mpc_landing/data/tables_5_6.csv``) give feet 1 and 2 in the pad frame of
Fig. 24, before and after centering.  The two feet are 225 mm apart in every row (checked in
the tests), so they are two adjacent feet of the AR.Drone's 225 mm foot square; the hull centre
is 112.5 mm to the right of the foot-1 -> foot-2 line's midpoint (an assumption: the thesis's
figure is not in the text), and the pad centre is where the centred feet sit, foot 1 at (0, 0)
and foot 2 at (0, 225) mm.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..units import fold_quarter
from .mechanics import MechanicsParams, centre, working_space

THESIS_TABLE2 = {0: 370.0, 10: 328.0, 20: 295.0, 30: 273.0}  # yaw deg -> side mm
SEQUENCES = {"thesis": b"C", "improved": b"M\x01C"}  # firmware commands from state O
FOOT_SPACING = 0.225  # m
PAD_CENTRE_FIG24 = np.array([0.1125, 0.1125])  # m, pad centre in the Fig. 24 frame


def workspace_table(params: MechanicsParams = MechanicsParams(), tol: float = 0.004,
                    sequence: str = "thesis", cache: Path | None = None) -> list:
    """Table 2 recomputed: ``[{"sequence", "yaw_deg", "side_mm", "thesis_mm"}]``.

    ``cache``: a folder keeping the table under a hash of everything it depends on (the
    centering's source, MuJoCo's version, ``params``, ``tol``, ``sequence``): a run of the same
    code reads it instead of recomputing (a 12 s MuJoCo bisection); any change misses."""
    path = None
    if cache is not None:
        path = Path(cache) / f"workspace-{_workspace_key(params, tol, sequence)}.json"
        try:
            rows = json.loads(path.read_text())
            if isinstance(rows, list) and len(rows) == len(THESIS_TABLE2):
                return rows
        except (OSError, ValueError):
            pass  # (missing or damaged: recompute)
    rows = [{"sequence": sequence, "yaw_deg": y,
             "side_mm": round(1000 * working_space(math.radians(y), params, tol=tol,
                                                   sequence=SEQUENCES[sequence]), 1),
             "thesis_mm": t} for y, t in THESIS_TABLE2.items()]
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(rows))
            tmp.replace(path)  # (atomic: a reader sees all or nothing)
        except OSError:
            pass  # (an unwritable cache: the result stands)
    return rows


def _workspace_key(params: MechanicsParams, tol: float, sequence: str) -> str:
    import hashlib

    from .mechanics import mujoco_module

    mujoco = mujoco_module()
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for path in (here / "mechanics.py", here / "emulator.py", here / "study.py",
                 here / "protocol.py", here.parent / "units.py"):  # (what centre() runs)
        h.update(path.read_bytes())
    h.update(f"{mujoco.__version__}|{params!r}|{tol!r}|{sequence}".encode())
    return h.hexdigest()[:20]


def default_cache() -> Path:
    """``$XDG_CACHE_HOME/mpc_landing`` (``~/.cache/mpc_landing``)."""
    import os

    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mpc_landing"


def feet_to_pose(f1, f2) -> tuple[float, float, float]:
    """Feet 1, 2 (m, Fig. 24 frame) -> hull (x, y, yaw) relative to the pad centre."""
    f1, f2 = np.asarray(f1, float), np.asarray(f2, float)
    d = f2 - f1
    yaw = math.atan2(-d[0], d[1])  # foot 1 -> 2 points along +y when centred
    right = np.array([d[1], -d[0]]) / max(np.linalg.norm(d), 1e-9)
    c = 0.5 * (f1 + f2) + FOOT_SPACING / 2 * right
    x, y = c - PAD_CENTRE_FIG24
    return float(x), float(y), yaw


def pose_to_feet(x: float, y: float, yaw: float):
    """Inverse of :func:`feet_to_pose` (m)."""
    c = np.array([x, y]) + PAD_CENTRE_FIG24
    d = FOOT_SPACING * np.array([-math.sin(yaw), math.cos(yaw)])
    right = np.array([d[1], -d[0]]) / FOOT_SPACING
    mid = c - FOOT_SPACING / 2 * right
    return mid - d / 2, mid + d / 2


@dataclass(frozen=True)
class Placement:
    n: int
    before: tuple  # (foot1, foot2), m
    after_thesis: tuple
    after_sim: tuple
    success: bool


class TablesError(ValueError):
    """A Tables 5-6 file that cannot be used."""


_COLUMNS = ("placement", "when", "foot1_x_mm", "foot1_y_mm", "foot2_x_mm", "foot2_y_mm")


def read_tables_5_6(path: Path) -> dict:
    """Tables 5-6 (CSV, ``mpc_landing/data/README.md``): ``{placement: {"before" | "after":
    (foot1, foot2)}}``, feet in m.  Every row is checked; a bad file raises
    :class:`TablesError` naming the row and the field."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TablesError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}"
                          ) from None
    rows = csv.DictReader(text.splitlines())
    if rows.fieldnames is None or any(c not in rows.fieldnames for c in _COLUMNS):
        raise TablesError(f"{path}: needs the columns {', '.join(_COLUMNS)}")
    out: dict = {}
    for line, r in enumerate(rows, start=2):
        try:
            n = int(r["placement"])
            feet = [float(r[c]) for c in _COLUMNS[2:]]
        except (TypeError, ValueError):
            raise TablesError(f"{path}, line {line}: placement must be an integer and the "
                              "feet numbers (mm)") from None
        if r["when"] not in ("before", "after") or not all(map(math.isfinite, feet)):
            raise TablesError(f"{path}, line {line}: 'when' must be before or after, the "
                              "feet finite (mm)")
        out.setdefault(n, {})[r["when"]] = (np.array(feet[:2]) / 1000,
                                           np.array(feet[2:]) / 1000)
    if not out or any(len(rec) != 2 for rec in out.values()):
        raise TablesError(f"{path}: every placement needs one 'before' and one 'after' row")
    return out


def simulate_tables_5_6(path: Path, params: MechanicsParams = MechanicsParams()):
    """Each of the 32 placements put down in the simulation and centred."""
    out = []
    for n, rec in sorted(read_tables_5_6(path).items()):
        x, y, yaw = feet_to_pose(*rec["before"])
        r = centre(x, y, yaw, params)
        out.append(Placement(n, rec["before"], rec["after"], pose_to_feet(*r.final),
                             r.success))
    return out


def table3(placements, simulated: bool = True) -> dict:
    """Table 3 statistics (mm) of the feet after centering; foot 2's y relative to 225."""
    cols = {"foot 1 x": [], "foot 1 y": [], "foot 2 x": [], "foot 2 y": []}
    for p in placements:
        f1, f2 = p.after_sim if simulated else p.after_thesis
        cols["foot 1 x"].append(1000 * f1[0])
        cols["foot 1 y"].append(1000 * f1[1])
        cols["foot 2 x"].append(1000 * f2[0])
        cols["foot 2 y"].append(1000 * f2[1] - 225.0)
    stats = {}
    for k, v in cols.items():
        a = np.array(v)
        stats[k] = {"minimum": float(a.min()), "maximum": float(a.max()),
                    "mean": float(a.mean()), "median": float(np.median(a)),
                    "variance": float(a.var(ddof=1)), "std": float(a.std(ddof=1))}
    return stats


@dataclass(frozen=True)
class Surrogate:
    """A fitted success region: the physics' outcome on a lattice of touchdown poses
    (x, y over +-``extent``, folded yaw in ``yaw_deg`` bins), interpolated trilinearly;
    success where the interpolated outcome is >= 0.5.  Yaw is folded by the hull's symmetry
    (90 deg, and the mirror: |yaw|); beyond the last bin centering fails."""

    extent: float  # m
    yaw_deg: tuple[float, ...]
    table: np.ndarray  # (n_yaw, n, n) of 0/1, [yaw, ix (x), iy (y)]

    def success(self, x: float, y: float, yaw: float) -> bool:
        a = abs(math.degrees(fold_quarter(yaw)))
        if a > self.yaw_deg[-1] or max(abs(x), abs(y)) > self.extent:
            return False
        n = self.table.shape[1]
        fx = (x + self.extent) / (2 * self.extent) * (n - 1)
        fy = (y + self.extent) / (2 * self.extent) * (n - 1)
        fa = float(np.interp(a, self.yaw_deg, np.arange(len(self.yaw_deg))))
        i0, j0, k0 = (min(int(v), m - 2) for v, m in ((fx, n), (fy, n),
                                                      (fa, len(self.yaw_deg))))
        u, v, w = fx - i0, fy - j0, fa - k0
        t = self.table
        val = 0.0
        for dk, wk in ((0, 1 - w), (1, w)):
            for di, wi in ((0, 1 - u), (1, u)):
                for dj, wj in ((0, 1 - v), (1, v)):
                    val += wk * wi * wj * t[k0 + dk, i0 + di, j0 + dj]
        return val >= 0.5


def fit_surrogate(params: MechanicsParams = MechanicsParams(), extent: float = 0.3,
                  n: int = 13, yaws=(0, 10, 20, 30, 40), sequence: str = "thesis"
                  ) -> Surrogate:
    """Simulate the lattice (``n`` x ``n`` x len(yaws) centerings) and keep the outcomes."""
    g = np.linspace(-extent, extent, n)
    table = np.zeros((len(yaws), n, n))
    for k, yd in enumerate(yaws):
        for i, x in enumerate(g):
            for j, y in enumerate(g):
                table[k, i, j] = centre(x, y, math.radians(yd), params,
                                        sequence=SEQUENCES[sequence]).success
    return Surrogate(extent, tuple(float(y) for y in yaws), table)


def validate_surrogate(s: Surrogate, params: MechanicsParams = MechanicsParams(),
                       n: int = 200, seed: int = 1) -> dict:
    """Agreement with the physics on ``n`` random held-out poses."""
    rng = np.random.default_rng(seed)
    agree, tp, fp, fn = 0, 0, 0, 0
    for _ in range(n):
        x, y = rng.uniform(-0.25, 0.25, 2)
        yaw = rng.uniform(-math.radians(45), math.radians(45))
        truth = centre(x, y, yaw, params).success
        pred = s.success(x, y, yaw)
        agree += truth == pred
        tp += truth and pred
        fp += pred and not truth
        fn += truth and not pred
    return {"poses": n, "agreement": agree / n, "false_success": fp / n,
            "missed_success": fn / n}


def calibrate(n: int = 60, seed: int = 0, around: MechanicsParams | None = None,
              spread: float = 0.15) -> tuple[MechanicsParams, list]:
    """Random search of the unknown dimensions and frictions against Table 2: uniform over
    plausible ranges, or within +-``spread`` (relative) of ``around``.  Returns the best
    parameters (largest relative error over the four yaw bins) and every trial."""
    rng = np.random.default_rng(seed)
    T = np.array(list(THESIS_TABLE2.values()))
    trials = []
    best = None
    for _ in range(n):
        if around is None:
            kw = dict(base=rng.uniform(0.54, 0.60), flap_length=rng.uniform(0.15, 0.25),
                      open_angle=math.radians(rng.uniform(0, 15)),
                      friction_flap=rng.uniform(0.2, 1.0), friction_base=rng.uniform(0.2, 0.8),
                      servo_torque=rng.uniform(0.3, 1.5))
        else:
            kw = {k: getattr(around, k) * rng.uniform(1 - spread, 1 + spread)
                  for k in ("flap_length", "open_angle", "friction_flap", "friction_base",
                            "servo_torque")}
            kw["base"] = max(0.535, around.base * rng.uniform(1 - spread / 5, 1 + spread / 5))
        p = MechanicsParams(**kw)
        ws = np.array([1000 * working_space(math.radians(y), p) for y in THESIS_TABLE2])
        err = float(np.max(np.abs(ws - T) / T))
        trials.append((err, kw, ws.tolist()))
        if best is None or err < best[0]:
            best = (err, p)
    return best[1], trials
