"""Check a sampled joint trajectory against the official Franka Panda limits.

Shared by the simulator (which refuses a bad trajectory without moving, as the real robot's
controller would reject it) and the actor (which checks before sending), so that no
trajectory outside the limits is ever sent. The check is sample by sample, with a 1e-6
relative tolerance only, so a trajectory generated exactly at the limits (Ruckig) passes.

Besides the given values, divided differences of the samples are checked too: by the mean
value theorem ``k! * f[t_i..t_i+k]`` equals the k-th derivative at some instant between the
samples, so it can never exceed the limit for a trajectory that respects it everywhere (no
false alarms), yet it catches samples whose declared velocities do not match their positions
and position-only trajectories that jump.
"""

from __future__ import annotations

import math

import numpy as np

from rearrange_common.config import Robot

REL_TOL = 1e-6
"""Relative slack on every limit: numeric noise only, never a real excess."""


def _divided(values: np.ndarray, times: np.ndarray, order: int) -> np.ndarray:
    """``order! * f[t_i, ..., t_i+order]`` per joint: bounded by the max |d^order f/dt^order|."""
    diff = values
    for k in range(1, order + 1):
        diff = (diff[1:] - diff[:-1]) / (times[k:] - times[:-k])[:, None]
    return diff * math.factorial(order)


def _matrix(name: str, values, n: int, problems: list[str]) -> np.ndarray | None:
    """``values`` as an (n, 7) float array, or None with the reason added to ``problems``."""
    if values is None:
        return None
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        problems.append(f"{name}: not numeric")
        return None
    if arr.shape != (n, 7):
        problems.append(f"{name}: shape {arr.shape}, expected ({n}, 7) for {n} samples of "
                        f"7 joints")
        return None
    finite = np.isfinite(arr)
    if not finite.all():  # argwhere only when something is wrong: it is the costly part
        bad = np.argwhere(~finite)
        i, j = bad[0]
        problems.append(f"{name}: non-finite value {arr[i, j]} at sample {i}, joint {j + 1} "
                        f"({len(bad)} in all)")
        return None
    return arr


def _bound(kind: str, values: np.ndarray, limit: np.ndarray, names: tuple[str, ...],
           out: list[str], span: int = 0) -> None:
    """Report every |value| above ``limit`` (per joint) with tolerance.

    ``span`` > 0 marks values from differences over samples i..i+span.
    """
    excess = np.abs(values) > limit * (1.0 + REL_TOL)
    if not excess.any():  # the usual case: skip argwhere's cost
        return
    for i, j in np.argwhere(excess):
        where = f"samples {i}-{i + span}" if span else f"sample {i}"
        out.append(f"{names[j]}: {kind} {values[i, j]:+.6g} exceeds the limit {limit[j]:.6g} "
                   f"at {where}")


def check_trajectory(
    times,
    positions,
    velocities=None,
    accelerations=None,
    robot: Robot | None = None,
    jerk: bool = False,
    max_reports: int = 50,
) -> list[str]:
    """All limit violations of a sampled 7-joint trajectory; empty when it is safe to send.

    ``times`` (N,) seconds from the start, strictly increasing; ``positions`` (N, 7) rad;
    ``velocities`` and ``accelerations`` optional (N, 7). ``robot`` defaults to
    ``config.cell().robot``. With ``jerk`` the jerk limits are checked too, by differences of
    the accelerations (given, or derived from the velocities or positions). Each message
    names the joint, the sample index, the value and the limit; at most ``max_reports``
    are returned, the last one saying how many more there were.
    """
    if robot is None:
        from rearrange_common import config

        robot = config.cell().robot
    problems: list[str] = []
    try:
        t = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        return ["times: not numeric"]
    if t.ndim != 1 or len(t) == 0:
        return [f"times: shape {t.shape}, expected a non-empty 1-D array"]
    if not np.all(np.isfinite(t)):
        return [f"times: non-finite value at sample {int(np.argmin(np.isfinite(t)))}"]
    if t[0] < 0.0:
        problems.append(f"times: first sample at {t[0]:.6g} s, must be >= 0")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        problems.append(f"times: not strictly increasing at sample {i + 1} "
                        f"({t[i]:.6g} s then {t[i + 1]:.6g} s)")
    n = len(t)
    q = _matrix("positions", positions, n, problems)
    v = _matrix("velocities", velocities, n, problems)
    a = _matrix("accelerations", accelerations, n, problems)
    if problems or q is None:
        return problems

    names = robot.joint_names
    lower, upper = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    out: list[str] = []
    low = q < lower - REL_TOL * np.abs(lower)
    high = q > upper + REL_TOL * np.abs(upper)
    outside = low | high
    for i, j in np.argwhere(outside) if outside.any() else ():
        side, lim = ("below the lower", lower[j]) if low[i, j] else ("above the upper", upper[j])
        out.append(f"{names[j]}: position {q[i, j]:+.6g} {side} limit {lim:+.6g} at sample {i}")

    vmax, amax, jmax = (np.asarray(x) for x in (robot.velocity, robot.acceleration, robot.jerk))
    # (kind, given samples or None, source for differences, its order below the kind)
    derived = [("velocity", v, q, 1), ("acceleration", a, v if v is not None else q,
                                        1 if v is not None else 2)]
    if jerk:
        source = next(s for s in ((a, 1), (v, 2), (q, 3)) if s[0] is not None)
        derived.append(("jerk", None, source[0], source[1]))
    limits = {"velocity": vmax, "acceleration": amax, "jerk": jmax}
    for kind, given, source, order in derived:
        if given is not None:
            _bound(kind, given, limits[kind], names, out)
        if n > order:
            label = f"{kind} implied by the samples"
            _bound(label, _divided(source, t, order), limits[kind], names, out, span=order)
    if len(out) > max_reports:
        more = len(out) - max_reports + 1
        out = out[: max_reports - 1] + [f"... and {more} more violations"]
    return out
