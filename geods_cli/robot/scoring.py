"""Scores of simulated episodes against their demonstrations.

Only the learned phase is compared with the demonstration: both paths are subsampled by arc
length to ``dtw_points`` points and compared by DTW (:mod:`geods_cli.robot.alignment`). Besides:
convergence, joint-limit violations, torque saturation, QP failures, controller time per tick;
with a push the deviation from the unpushed path and the recovery time; with an obstacle the
minimum clearance of the flange origin.
"""

from __future__ import annotations

import numpy as np

from geods_cli.robot.alignment import arc_length_subsample, dtw
from geods_cli.robot.episode import Episode
from geods_cli.robot.model import PandaModel
from geods_cli.robot.settings import SimulateSettings

__all__ = ["STOP_CAUSES", "aggregate_metrics", "episode_metrics", "stop_cause"]

STOP_CAUSES = ("converged", "approach_failed", "joint_limit", "singularity", "torque_saturation",
               "time_limit", "stalled")
"""Why an episode ended (:func:`stop_cause`), in the order they are tested."""
SINGULAR_MANIPULABILITY = 0.02
"""Position manipulability √det(J_v J_vᵀ) (m³) below which the arm counts as singular (0 where
it is stretched out or folded; a comfortably bent Panda has about 0.1)."""
LIMIT_SLACK = 0.02
"""rad beyond the controller's own limit margin within which a joint counts as on its limit."""
SATURATION_WINDOW = 1.0
"""s at the end of an episode in which a clipped torque counts as its stop cause."""


def manipulability(model: PandaModel, q: np.ndarray) -> float:
    """Position manipulability √det(J_v J_vᵀ) of the flange at ``q`` (0 at a singularity)."""
    Jv = model.jacobian(q)[:3]
    return float(np.sqrt(max(np.linalg.det(Jv @ Jv.T), 0.0)))


def _limit_margin(settings: SimulateSettings) -> float:
    """Distance (rad) from a position limit at which the chosen controller starts holding a
    joint back: its position margin (QPs) or the limit shield's zone (operational space)."""
    c = settings.controller
    return {"qp_ik": c.qp_ik.position_margin, "qp_id": c.qp_id.position_margin,
            "operational_space": c.operational_space.limit_zone}.get(c.name, 0.0)


def stop_cause(ep: Episode, model: PandaModel, settings: SimulateSettings) -> tuple[str, str]:
    """Why ``ep`` ended, one of :data:`STOP_CAUSES`, and the reason in words (empty when it
    converged). Tested in order at the last tick: a joint within the controller's limit margin
    plus :data:`LIMIT_SLACK` of a position limit; the position manipulability below
    :data:`SINGULAR_MANIPULABILITY`; a torque clipped at its effort limit in the last
    :data:`SATURATION_WINDOW` s; the time limit with the flange faster than ``settle_speed``;
    else it stalled (at rest short of x* with none of these)."""
    if ep.converged:
        return "converged", ""
    if ep.approach_failed:
        return "approach_failed", (f"did not reach the demonstration's start within "
                                   f"{settings.approach_timeout:g} s of the approach's end")
    dist = float(np.linalg.norm(ep.p[-1] - ep.origin))
    short = f"stopped {dist * 1000:.1f} mm from x*"
    q = ep.q[-1]
    lim = model.limits
    to_lo, to_hi = q - lim.lower, lim.upper - q
    room = np.minimum(to_lo, to_hi)
    j = int(np.argmin(room))
    margin = _limit_margin(settings)
    if room[j] < margin + LIMIT_SLACK:
        side = "lower" if to_lo[j] < to_hi[j] else "upper"
        return "joint_limit", (f"{short}: joint {j + 1} is {room[j]:.3f} rad from its {side} limit "
                               f"(the {settings.controller.name} controller holds joints "
                               f"{margin:g} rad away)")
    w = manipulability(model, q)
    if w < SINGULAR_MANIPULABILITY:
        return "singularity", (f"{short}: the arm is singular there (position manipulability "
                               f"{w:.4f}, below {SINGULAR_MANIPULABILITY:g})")
    tail = ep.t >= ep.t[-1] - SATURATION_WINDOW
    if ep.saturated[tail].any():
        return "torque_saturation", (f"{short}: a torque is clipped at its effort limit in the "
                                     f"last {SATURATION_WINDOW:g} s")
    speed = float(np.linalg.norm(ep.v[-1]))
    if speed >= settings.settle_speed:
        return "time_limit", (f"{short}: the {settings.timeout:g} s time limit, still moving at "
                              f"{speed * 1000:.1f} mm/s")
    return "stalled", (f"{short}: at rest ({speed * 1000:.2f} mm/s) with no joint on its limit, "
                       "no singularity and no torque clipped")


def episode_metrics(ep: Episode, model: PandaModel, settings: SimulateSettings,
                    nominal: Episode | None = None) -> dict[str, float]:
    """Per-episode numbers (the keys of :func:`aggregate_metrics`, before aggregation over the
    demonstrations); ``nominal`` is the unpushed episode of a pushed one."""
    lim = model.limits
    pos_viol = lim.position_violated(ep.q).any(axis=1)
    vel_viol = lim.velocity_violated(ep.dq).any(axis=1)
    out: dict[str, float] = {
        "converged": float(ep.converged),
        "approach_failed": float(ep.approach_failed),
        "final_error": float(np.linalg.norm(ep.p[-1] - ep.origin)),
        "position_violation_ticks": int(pos_viol.sum()),
        "velocity_violation_ticks": int(vel_viol.sum()),
        "limit_violations": int((pos_viol | vel_viol).sum()),
        "torque_saturation_ticks": int(ep.saturated.sum()),
        "qp_failures": int(ep.qp_failures),
        "qp_fallbacks": int(ep.qp_fallbacks),
        "ticks": int(len(ep.t)),
        "final_speed": float(np.linalg.norm(ep.v[-1])),
        "manipulability_end": manipulability(model, ep.q[-1]),
    }
    out["stop_cause"], out["stop_detail"] = stop_cause(ep, model, settings)
    sl = ep.learned
    path = ep.p[sl]
    out["duration_s"] = float(len(path) * settings.world.time_step)
    if len(path) >= 2:
        stride = max(1, int(round(1.0 / (settings.record_hz * settings.world.time_step))))
        path_rec = np.vstack([path[::stride], path[-1:]])
        a = path_rec[arc_length_subsample(path_rec, settings.dtw_points)]
        b = ep.reference[arc_length_subsample(ep.reference, settings.dtw_points)]
        out["dtwd"], _ = dtw(a, b, "sqeuclidean")
        out["dtwd_paper_text"], length = dtw(a, b, "euclidean")
        out["dtwd_per_point"] = out["dtwd_paper_text"] / length
    else:
        out["dtwd"] = out["dtwd_paper_text"] = out["dtwd_per_point"] = float("nan")
    if settings.obstacle.enabled and len(path):
        c = ep.origin + np.asarray(settings.obstacle.center, float)
        clearance = np.linalg.norm(path - c, axis=1) - settings.obstacle.radius
        out["obstacle_min_clearance"] = float(clearance.min())
    if ep.push_window is not None:
        i0, i1 = ep.push_window
        ref = nominal.p[nominal.learned] if nominal is not None else None
        if ref is not None and len(ref):
            after = ep.p[i0:]
            dev = _set_distance(after, ref[:: max(1, len(ref) // 2000)])
            out["push_peak_deviation"] = float(dev.max())
            out["push_displacement_at_release"] = float(dev[min(i1 - i0, len(dev) - 1)])
            far = np.nonzero(dev > settings.push.recovery_distance)[0]
            rec = (far[-1] + 1) if len(far) else 0
            # seconds after the force ends (0 if it never left the band after release)
            out["push_recovery_time"] = (
                float(max(0, rec - (i1 - i0)) * settings.world.time_step)
                if rec < len(dev) else float("nan"))
        out["push_recovered"] = float(ep.converged)
    return out


def _set_distance(a: np.ndarray, b: np.ndarray, chunk: int = 2000) -> np.ndarray:
    """For each row of a, the distance to the nearest row of b."""
    out = np.empty(len(a))
    for s in range(0, len(a), chunk):
        d = a[s:s + chunk, None, :] - b[None, :, :]
        out[s:s + chunk] = np.sqrt((d ** 2).sum(-1).min(1))
    return out


def aggregate_metrics(per: list[dict[str, float]], ticks_us: np.ndarray,
                      breakdown_us: np.ndarray, controller: str,
                      names: list[str] | None = None) -> dict[str, float]:
    """The flat metrics of a simulation from the per-episode ones ``per``, the total controller
    time of every tick ``ticks_us`` (µs) and its split ``breakdown_us`` (ticks, 3: dynamics, ds,
    solve).

    Keys: ``dtwd`` (mean over demos; sqrt of the minimal summed squared distance, m,
    un-normalised — the authors' code), ``dtwd_std``, ``dtwd_paper_text`` (textbook DTW:
    minimal sum of Euclidean distances, m), ``dtwd_per_point`` (that divided by the
    alignment length: mean distance between aligned points, m), ``final_error`` (mean
    distance to the attractor at the end, m), ``converged`` (fraction), ``duration_s``
    (mean learned-phase length), ``limit_violations`` (ticks with any joint outside its
    position limits or above its velocity limit, summed over demos; also split into
    ``position_violation_ticks`` / ``velocity_violation_ticks``), ``torque_saturation_ticks``
    (ticks where the commanded torque exceeded the effort limit and was clipped),
    ``qp_failures`` (ticks whose QP status was not ``solved``), ``qp_fallbacks`` (ticks whose
    solution was unusable), ``approach_failed``, ``tick_median_us``, ``tick_p99_us``,
    ``rate_hz`` (= 1e6 / tick_median_us), ``tick_{dynamics,ds,solve}_median_us``; with a push
    ``push_peak_deviation`` (m, from the unpushed path), ``push_displacement_at_release``,
    ``push_recovery_time`` (s after the force ends until the path stays within
    ``recovery_distance`` of the unpushed one), ``push_recovered`` (fraction converged); with
    an obstacle ``obstacle_min_clearance`` (m, min over demos), ``obstacle_collisions``.
    Why the episodes ended (:func:`stop_cause`): ``stop_causes`` (cause → count), ``stop_cause``
    (``"converged"`` when all did, else ``"<demo>: <reason>"`` of each that did not, joined by
    "; ") and ``episodes`` (per demonstration, ``names`` giving them: ``demo``,
    ``final_error``, ``stop_cause``, ``stop_detail``).
    """
    keys_mean = ["dtwd", "dtwd_paper_text", "dtwd_per_point", "final_error", "converged",
                 "duration_s"]
    keys_sum = ["limit_violations", "position_violation_ticks", "velocity_violation_ticks",
                "torque_saturation_ticks", "qp_failures", "qp_fallbacks", "approach_failed"]
    out: dict[str, float] = {"controller": controller, "n_demos": len(per)}
    for k in keys_mean:
        vals = np.array([d[k] for d in per], float)
        out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    finite = [d["dtwd"] for d in per if np.isfinite(d["dtwd"])]
    out["dtwd_std"] = float(np.std(finite)) if finite else float("nan")
    for k in keys_sum:
        out[k] = int(sum(d[k] for d in per))
    for k in ("obstacle_min_clearance",):
        if all(k in d for d in per):
            out[k] = float(min(d[k] for d in per))
            out["obstacle_collisions"] = int(sum(d[k] < 0 for d in per))
    for k in ("push_peak_deviation", "push_displacement_at_release", "push_recovery_time",
              "push_recovered"):
        if all(k in d for d in per):
            vals = np.array([d[k] for d in per], float)
            out[k] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    names = names if names is not None else [f"demo_{i + 1}" for i in range(len(per))]
    causes = [d["stop_cause"] for d in per]
    out["stop_causes"] = {c: causes.count(c) for c in STOP_CAUSES if c in causes}
    short = [f"{n}: {d['stop_detail']}" for n, d in zip(names, per) if d["stop_cause"] != "converged"]
    out["stop_cause"] = "; ".join(short) if short else "converged"
    out["episodes"] = [{"demo": n, "final_error": d["final_error"], "stop_cause": d["stop_cause"],
                        "stop_detail": d["stop_detail"]} for n, d in zip(names, per)]
    out["tick_median_us"] = float(np.median(ticks_us))
    out["tick_p99_us"] = float(np.percentile(ticks_us, 99))
    out["rate_hz"] = 1e6 / out["tick_median_us"]
    for j, name in enumerate(("dynamics", "ds", "solve")):
        out[f"tick_{name}_median_us"] = float(np.median(breakdown_us[:, j]))
    return out
