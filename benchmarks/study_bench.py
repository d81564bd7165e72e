"""The study runner's speed: N MPC landings (S0, seeds 0..N-1) on 1 and 2 pool workers and on
a Dask LocalCluster of 2, each into a fresh ledger; the ledger's share of the trial time.

    .venv/bin/python benchmarks/study_bench.py [N]     (the issue's figure: N = 400)

Prints one JSON line per run and the ratios: 2 workers against 1 (target >= 1.8x), the
ledger's writes against the trials' own time (<= 3 %), Dask against the pool (within 15 %).
"""

import json
import os
import tempfile
from pathlib import Path

from mpc_landing.cli.common import Parser, count
from mpc_landing.study.config import parse
from mpc_landing.study.runner import run


def main() -> None:
    ap = Parser(prog="study_bench", description=__doc__.splitlines()[0])
    ap.add_argument("n", type=count(1, 10**6), nargs="?", default=400)
    n = ap.parse_args().n
    study = parse({"study": {"name": "bench", "seeds": n, "controllers": ["mpc"]},
                   "base": {"scenario": "s0_calm"}})
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, kw in (("pool-1", {"workers": 1}), ("pool-2", {"workers": 2}),
                          ("dask-local-2", {"workers": 2, "dask": "local"})):
            r = run(study, Path(tmp) / f"{label}.sqlite", progress=False, **kw)
            out[label] = r
            print(json.dumps({"run": label, **{k: round(v, 3) if isinstance(v, float) else v
                                               for k, v in r.items()}}), flush=True)
    one, two, dk = out["pool-1"], out["pool-2"], out["dask-local-2"]
    print(json.dumps({
        "cores": os.cpu_count(), "trials": n,
        "speedup_2_workers": round(one["seconds"] / two["seconds"], 3),
        "ledger_share_of_wall_1_worker": round(one["ledger_seconds"] / one["seconds"], 5),
        "dask_over_pool": round(dk["seconds"] / two["seconds"], 3)}))


if __name__ == "__main__":
    main()
