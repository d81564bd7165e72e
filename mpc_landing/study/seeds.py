"""``land --seeds N``: a one-cell study (the study runner and its ledger), summarised as a
study report summarises a cell.  The one seed runner: the CLI and the benchmarks use it."""

from __future__ import annotations

import tempfile
from pathlib import Path

from .config import Study
from .report import cell_table, trials_frame
from .runner import run


def seed_statistics(scenario, controller: str, seeds: int, seed_start: int = 0,
                    camera: str = "model", workers: int | None = None, db=None,
                    progress: bool = False) -> dict:
    """Seeds ``seed_start .. seed_start + seeds - 1`` of ``scenario`` with ``controller`` on
    ``workers`` processes (``db``: keep the ledger there, else a temporary one): success with
    its Wilson 95 % interval, the touchdown error (median, p95, worst), yaw p95, time to land
    and the failures counted by kind.  A :class:`~.config.StudyError` for a ``db`` of another
    study.  After a Ctrl-C (the landings in flight finished), the statistics of those flown:
    ``interrupted`` set, ``flown`` below ``seeds``."""
    source = {"study": {"name": "land", "seeds": seeds, "seed_start": seed_start,
                        "controllers": [controller], "camera": camera},
              "base": scenario.values(), "sweep": []}
    study = Study(name="land", seeds=seeds, seed_start=seed_start, controllers=(controller,),
                  camera=camera, base=scenario, overrides={}, sweeps=(), source=source)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(db) if db else Path(tmp) / "land.sqlite"
        ran = run(study, path, workers=workers, progress=progress)
        df, _, _, _ = trials_frame(path)
    if df.empty:  # (stopped before any landing finished)
        return {"scenario": scenario.name, "controller": controller, "seeds": seeds,
                "seed_start": seed_start, "flown": 0, "interrupted": ran["interrupted"]}
    (c,) = cell_table(df, [])
    return {"scenario": scenario.name, "controller": controller, "seeds": seeds,
            "seed_start": seed_start, "flown": c["trials"], "interrupted": ran["interrupted"],
            "success": c["success"],
            "success_wilson95": list(c["wilson95"]),
            "touchdown_error_median_m": c["error_median_m"],
            "touchdown_error_p95_m": c["error_p95_m"], "touchdown_error_worst_m": c["error_max_m"],
            "yaw_offset_p95_deg": c["yaw_p95_deg"], "time_to_land_median_s": c["time_median_s"],
            "touchdown_speed_p95_m_s": c["touchdown_speed_p95_m_s"],
            "touchdown_sink_p95_m_s": c["touchdown_sink_p95_m_s"], "failures": c["failures"]}
