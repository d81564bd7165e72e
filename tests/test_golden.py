"""The regression net: a few landings' summaries as numbers (not pickles), recorded from the
code before the onboard/sim split.  A change that moves any of them must update
``tests/golden/landings.json`` in its own commit and say why (``--regen-golden``: run this
file with ``MPC_LANDING_REGEN_GOLDEN=1``)."""

import json
import os
from pathlib import Path

import pytest

from mpc_landing.trials.simulated import run_landing
from mpc_landing.world.scenario import Scenario

GOLDEN = Path(__file__).parent / "golden" / "landings.json"
CASES = [(sc, ctl, seed) for sc in ("static", "moving") for ctl in ("mpc", "lqr-k3")
         for seed in (0, 1, 2)]


def _summary(sc: str, ctl: str, seed: int) -> dict:
    r = run_landing(Scenario.load(sc), ctl, seed, mechanics="surrogate")
    return {"success": r.success, "failure": r.failure,
            "touchdown_error_m": r.touchdown_error_m, "yaw_offset_deg": r.yaw_offset_deg,
            "duration_s": r.duration_s,
            "events": [[round(t, 6), s] for t, s, _ in r.states]}


def _key(sc, ctl, seed):
    return f"{sc}/{ctl}/{seed}"


if os.environ.get("MPC_LANDING_REGEN_GOLDEN"):
    GOLDEN.write_text(json.dumps({_key(*c): _summary(*c) for c in CASES}, indent=1) + "\n")


@pytest.mark.parametrize("sc, ctl, seed", CASES)
def test_landing_matches_golden(sc, ctl, seed):
    want = json.loads(GOLDEN.read_text())[_key(sc, ctl, seed)]
    got = _summary(sc, ctl, seed)
    assert got["success"] == want["success"] and got["failure"] == want["failure"]
    assert [s for _, s in got["events"]] == [s for _, s in want["events"]]
    # event times are whole plant steps: equal to well below one step (33 ms)
    assert [t for t, _ in got["events"]] == pytest.approx([t for t, _ in want["events"]],
                                                          abs=1e-6)
    for k in ("touchdown_error_m", "yaw_offset_deg", "duration_s"):
        if want[k] is None:
            assert got[k] is None, k
        else:  # the same arithmetic: equal to rounding
            assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-12), k
