"""Per-tick cost of the controllers (``make bench``): prints the split into DS query, dynamics
(pinocchio + orientation DS) and solve (QP update + solve, or the closed-form law), plus the
pybullet step, for each controller on the same short episode.

Run with ``OMP_NUM_THREADS=1``; numbers are wall-clock medians on the current machine.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

__all__ = ["bench_controllers"]


def bench_controllers(names: Sequence[str] = ("operational_space", "qp_ik", "qp_id"),
                      seconds: float = 3.0, ds_first: Callable | None = None,
                      ds_second: Callable | None = None,
                      printer: Callable[[str], None] = print) -> dict[str, dict[str, float]]:
    """Time every controller on a short linear-DS episode and print a table.

    Parameters
    ----------
    names : controller names
    seconds : simulated seconds of the learned phase per controller
    ds_first, ds_second : DS callables in DS coordinates (default: :func:`linear_ds` with K = 1)
    printer : where lines go (default ``print``)

    Returns
    -------
    dict
        Per controller: medians and p99 (µs) of ``ds``, ``dynamics``, ``solve``, ``total`` and
        ``step`` (pybullet), ``rate_hz`` (1e6 / median total), ``qp_iterations_median``,
        ``osqp_median_us`` (OSQP's own update-to-solution time, inside ``solve``),
        ``qp_failures``.
    """
    from geods_cli.robot.controllers import (ControllerSettings, QPIDController, QPIKController, RobotState,
                                             make_controller)
    from geods_cli.robot.model import PandaModel
    from geods_cli.robot.episode import linear_ds
    from geods_cli.robot.settings import SimulateSettings
    from geods_cli.robot.world import PandaWorld

    f1, f2 = linear_ds(1.0)
    ds_first = ds_first or f1
    ds_second = ds_second or f2
    model = PandaModel()
    settings = SimulateSettings(attractor=(0.5, 0.15, 0.3), task_offset=(0.0, 0.0, 0.0))
    origin = np.asarray(settings.attractor)
    start = np.array([0.45, -0.15, 0.42])
    _, R_home = model.fk(np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785398163397]))
    q0 = model.inverse_kinematics(start, np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.7854]),
                                  R=R_home)
    results: dict[str, dict[str, float]] = {}
    n = int(seconds / settings.world.time_step)
    with PandaWorld(settings.world) as world:
        for name in names:
            ctrl = make_controller(ControllerSettings(name=name), model, settings.world.time_step)
            world.reset(q0)
            state = RobotState(q0.copy(), np.zeros(7))
            ctrl.reset(state)
            if ctrl.order == 1:
                def ds(p, _f=ds_first):
                    return _f(p - origin)
            else:
                def ds(p, v, _f=ds_second):
                    return _f(p - origin, v)
            rec = np.zeros((n, 5))
            iters = np.zeros(n)
            osqp_s = np.zeros(n)
            for i in range(n):
                q, dq = world.read()
                state.q, state.dq = q, dq
                tau = ctrl.command(state, ds)
                t0 = time.perf_counter()
                world.step(np.clip(tau, -model.limits.effort, model.limits.effort))
                step = time.perf_counter() - t0
                tm = ctrl.timing
                rec[i] = (tm.ds, tm.dynamics, tm.solve, tm.total, step)
                qp = ctrl.qp if isinstance(ctrl, (QPIKController, QPIDController)) else None
                iters[i] = qp.iterations if qp is not None else 0
                osqp_s[i] = qp.run_time if qp is not None else 0.0
            us = rec[n // 10:] * 1e6  # drop the warm-up
            med, p99 = np.median(us, 0), np.percentile(us, 99, 0)
            r = {}
            for j, key in enumerate(("ds", "dynamics", "solve", "total", "step")):
                r[f"{key}_median_us"] = float(med[j])
                r[f"{key}_p99_us"] = float(p99[j])
            r["rate_hz"] = 1e6 / r["total_median_us"]
            r["qp_iterations_median"] = float(np.median(iters[n // 10:]))
            r["osqp_median_us"] = float(np.median(osqp_s[n // 10:]) * 1e6)
            r["qp_failures"] = float(ctrl.qp_failures)
            results[name] = r
    printer(f"{'controller':<18} {'ds':>7} {'dynamics':>9} {'solve':>7} {'total':>7} "
            f"{'p99':>7} {'rate Hz':>8} {'QP it':>6} {'osqp':>6} {'bullet':>7}   (µs, medians)")
    for name, r in results.items():
        printer(f"{name:<18} {r['ds_median_us']:7.1f} {r['dynamics_median_us']:9.1f} "
                f"{r['solve_median_us']:7.1f} {r['total_median_us']:7.1f} "
                f"{r['total_p99_us']:7.1f} {r['rate_hz']:8.0f} {r['qp_iterations_median']:6.0f} "
                f"{r['osqp_median_us']:6.1f} {r['step_median_us']:7.1f}")
    return results


if __name__ == "__main__":  # pragma: no cover
    bench_controllers()
