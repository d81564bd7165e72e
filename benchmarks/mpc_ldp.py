"""The landing MPC's QP solved as posed and in its least-distance form, side by side.

    .venv/bin/python benchmarks/mpc_ldp.py [--seconds 30] [--rounds 5]

The MPC hands daqp, its default conic solver, the least-distance form of the condensed QP:
with the constant Hessian factored once, H = R'R, and z = R^-1 y, it solves min 1/2 y'y +
(R^-T g)'y subject to the rows A R^-1 y <= uba and the bounds on z as rows of R^-1
(``control/mpc_qp.py``).  daqp, a dual active-set solver, makes that transformation itself at
every call when it is given H.  (qpOASES and OSQP were slower on the least-distance form, 1.5x
and 1.4x, and get the QP as posed.)

This script flies the ``bench loop`` landing (the driving robot, held in APPROACH) for
``--seconds`` with the MPC and records the parameters of every MPC call.  It then builds the
same function with the QP as posed (H, A and the bounds as they are; the gradient and the row
bounds of ``qp_data``) and replays the recorded calls through both, interleaved, in one
process: the best mean microseconds per call of each over ``--rounds``, their ratio, and the
largest difference of the planned moves.
"""

import time

import casadi as ca
import numpy as np

from mpc_landing.bench import loop_bench_setup
from mpc_landing.cli.common import Parser, count, number
from mpc_landing.control import mpc as mpc_module
from mpc_landing.control.mpc_qp import _problem
from mpc_landing.trials.simulated import run_landing


def record(seconds: float) -> tuple[list, object]:
    """The parameter vectors of every MPC call in the bench landing, and its settings."""
    calls, settings = [], set()
    step = mpc_module.LandingMPC.step

    def recording(self, t, state, reference):
        trigger = self._trigger

        def kept():
            calls.append([a.copy() for a in self._in])
            trigger()

        self._trigger = kept
        settings.add(self.settings)
        try:
            return step(self, t, state, reference)
        finally:
            self._trigger = trigger

    mpc_module.LandingMPC.step = recording
    try:
        sc, hold = loop_bench_setup(seconds)
        run_landing(sc, "mpc", 0, mechanics="surrogate", sequencer=hold)
    finally:
        mpc_module.LandingMPC.step = step
    (only,) = settings  # (one MPC flies the landing)
    return calls, only


def posed_function(p) -> ca.Function:
    """The MPC's function with the QP handed to daqp as posed."""
    qp = ca.conic("posed", "daqp", {"h": ca.DM(p.H).sparsity(), "a": ca.DM(p._A).sparsity()},
                  {"error_on_fail": False})
    args = p.function.mx_in()
    g, uba, lbx, ubx = p.qp_data(*args[:-1])
    z = qp(h=ca.DM(p.H), g=g, a=ca.DM(p._A), lba=-ca.inf, uba=uba, lbx=lbx, ubx=ubx,
           x0=args[-1])["x"]
    return ca.Function("posed_mpc", args, [z])


def replay(f: ca.Function, calls: list) -> tuple[float, np.ndarray]:
    """Seconds per call of ``f`` over ``calls`` (through a buffer, as the MPC calls it), and
    the solutions."""
    buf, trigger = f.buffer()
    ins = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
    outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
    for i, a in enumerate(ins):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate(outs):
        buf.set_res(i, memoryview(a))
    z = np.zeros((len(calls), f.nnz_out(0)))
    t0 = time.perf_counter()
    for k, call in enumerate(calls):
        for a, v in zip(ins, call):
            a[:] = v
        trigger()
        z[k] = outs[0]
    return (time.perf_counter() - t0) / len(calls), z


def main() -> None:
    ap = Parser(prog="mpc_ldp", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=number(1.0, 600.0, "s"), default=30.0,
                    help="the landing flown to record the calls")
    ap.add_argument("--rounds", type=count(1, 1000), default=5)
    args = ap.parse_args()
    calls, settings = record(args.seconds)
    p = _problem(settings)
    ours, posed = p.function, posed_function(p)
    best, z = {"posed": np.inf, "ours": np.inf}, {}
    for _ in range(args.rounds):
        for key, f in (("posed", posed), ("ours", ours)):
            sec, z[key] = replay(f, calls)
            best[key] = min(best[key], sec)
    nb = p.n_blocks * 4
    print(f"{len(calls)} MPC calls of the bench landing ({args.seconds:g} s), {p._n} variables, "
          f"{p._m} rows, daqp; best of {args.rounds} rounds, us per call:")
    print(f"  QP as posed         {1e6 * best['posed']:7.1f}")
    print(f"  least-distance form {1e6 * best['ours']:7.1f}  "
          f"(ratio {best['ours'] / best['posed']:.2f})")
    print(f"  largest difference of the planned moves: "
          f"{float(np.abs(z['ours'][:, :nb] - z['posed'][:, :nb]).max()):.1e}")


if __name__ == "__main__":
    main()
