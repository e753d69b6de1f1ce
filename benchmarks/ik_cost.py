"""Cost of one control step of the arm simulator, against the bare physics (not a test).

Prints microseconds per control step and per arm for:

- ``floor``: the physics substeps alone, open loop, in one ``mujoco.rollout`` call over the same
  batch and the same number of steps (the cheapest MuJoCo can step this model);
- ``dls``: the simulator's hooks (read the pen tip, vectorized DLS, set the servos, step the
  substeps) on the whole batch — the cost of a control step without the method;
- ``dls+loop``: ``ArmSimulator.simulate`` with the ``linear`` method, the shared lockstep loop's
  bookkeeping included (per control step actually taken);
- ``mink``: the same hooks with mink's QP, one arm at a time.

Times are the CPU time of this process (``time.process_time``; everything here runs on one
thread), so that a shared machine does not inflate them; on an idle machine they are the wall
time.

Usage::

    python benchmarks/ik_cost.py [--shape Angle] [--batch 1 16 64 128 256] [--steps 300]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout

from armbench.data import load_dataset
from armbench.methods import make_method
from armbench.scenarios import draw_params
from armbench.sim.arm import ArmSimulator
from armbench.sim.base import setup_trial


def _hooks(sim: ArmSimulator, shape, setups, steps: int) -> float:
    """Seconds for ``steps`` control steps through the simulator's hooks."""
    state = sim._begin(shape, setups)
    K = len(setups)
    target = np.array([s.target for s in setups])
    active = np.ones(K, bool)
    tic = time.process_time()
    for n in range(steps):
        x, _ = sim._observe(state)
        v = -1.0 * (x - target)
        sim._advance(state, v, n * shape.dt, active, target)
    return time.process_time() - tic


def _floor(sim: ArmSimulator, shape, K: int, nsub: int, steps: int) -> float:
    """Seconds for the same physics steps in one open-loop rollout call."""
    m, _ = sim.physics(shape.dt)
    d = mujoco.MjData(m)
    q = sim.geometry.inverse(np.array([0.0, 0.3]))
    d.qpos[:] = q
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    s0 = np.empty(mujoco.mj_stateSize(m, full))
    mujoco.mj_getState(m, d, s0, full)
    init = np.tile(s0, (K, 1))
    ctrl = np.zeros((K, steps * nsub, m.nu))
    ctrl[..., 0] = 0.1
    with rollout.Rollout(nthread=0) as r:
        tic = time.process_time()
        r.rollout(m, d, init, ctrl, nstep=steps * nsub)
        return time.process_time() - tic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shape", default="Angle")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 16, 64, 128, 256])
    ap.add_argument("--steps", type=int, default=300, help="control steps per measurement")
    ap.add_argument("--mink-batch", type=int, default=16, help="arms for the mink measurement")
    ap.add_argument("--timestep", type=float, default=None, help="override the physics step [s]")
    args = ap.parse_args()

    shape = load_dataset()[args.shape]
    over = {"timestep": args.timestep} if args.timestep else None
    dls, mnk = ArmSimulator(ik="dls", overrides=over), ArmSimulator(ik="mink", overrides=over)
    _, nsub = dls.physics(shape.dt)
    print(
        f"shape {shape.name}: control period {shape.dt * 1e3:.2f} ms, {nsub} substeps of "
        f"{shape.dt / nsub * 1e3:.2f} ms; {args.steps} control steps; µs per control step"
    )
    print(
        f"{'arms':>5} {'floor/arm':>10} {'dls/arm':>9} {'ratio':>6} {'loop/arm':>9} {'ratio':>6}"
        f" {'dls batch':>10}"
    )
    method = make_method("linear").fit(shape)
    for K in args.batch:
        setups = [setup_trial(shape, draw_params(shape, "none", k)) for k in range(K)]
        # interleave and keep the best of 3, the machine may be shared
        f = min(_floor(dls, shape, K, nsub, args.steps) for _ in range(3))
        h = min(_hooks(dls, shape, setups, args.steps) for _ in range(3))
        tic = time.process_time()
        out = dls.simulate(method, shape, setups)
        loop = time.process_time() - tic
        nloop = max(len(o.trajectory) for o in out if o.trajectory is not None)
        us = 1e6 / (args.steps * K)
        print(
            f"{K:5d} {f * us:10.2f} {h * us:9.2f} {h / f:6.2f} {loop * 1e6 / (nloop * K):9.2f} "
            f"{loop / nloop / (f / args.steps):6.2f} {h * 1e6 / args.steps:10.1f}"
        )
    K = args.mink_batch
    setups = [setup_trial(shape, draw_params(shape, "none", k)) for k in range(K)]
    steps = max(20, args.steps // 5)
    f = min(_floor(mnk, shape, K, nsub, steps) for _ in range(3))
    h = _hooks(mnk, shape, setups, steps)
    us = 1e6 / (steps * K)
    print(f"mink, {K} arms: {h * us:.1f} µs per arm per control step (floor {f * us:.2f}, ratio {h / f:.1f})")


if __name__ == "__main__":
    main()
