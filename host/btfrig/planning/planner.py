"""From a sampling product to a plan: policy, kinematics, order, steps, times.

1. Every (light, view) pair of the product, light-major (the naive shooting order).
2. Pairs closer than the lamp may come to the lens (the coincident, retro-reflection
   pairs above all) are dropped (`skip`) or have their light moved to the nearest
   reachable direction (`shift`, the default, as in the Bonn data).
3. Inverse kinematics for every pair; what no pose reaches is listed with the reason.
4. The captures are ordered for least motion time (btfrig.planning.sequencing).
5. The turntable is unwound along that order (the equivalent angles inside the
   cable's travel that cost least motion, btfrig.planning.sequencing.unwind), then every joint is quantised to integer
   microsteps on its absolute position (btfrig.planning.joint_steps).
6. Achieved directions, angle errors and move times come from those integer steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from btfrig.planning import kinematics, joint_steps, schemes
from btfrig.planning.capture_time import ShutterTiming, capture_timeline
from btfrig.planning.motion_time import MoveModel
from btfrig.planning.plan_file import Capture, Directions, Dropped, Plan
from btfrig.rig import JOINT_NAMES, Rig
from btfrig.planning.sequencing import order_poses, unwind

Policy = Literal["skip", "shift"]
COINCIDENT_RAD = 1e-9


def start_pose_steps(rig: Rig) -> np.ndarray:
    """The pose a session starts from: every joint at 0°, or the travel end nearest it."""
    out = []
    for name in JOINT_NAMES:
        j = rig.joints[name]
        lo, hi = joint_steps.target_steps(j)
        out.append(min(hi, max(lo, joint_steps.angle_to_steps(j, 0.0))))
    return np.array(out, np.int64)


def continuous_joints(rig: Rig) -> np.ndarray:
    """Mask of joints whose travel spans a full turn: any angle has an equivalent inside."""
    return np.array([rig.joints[n].travel_deg.max - rig.joints[n].travel_deg.min >= 360.0 for n in JOINT_NAMES])


def shift_separation_deg(rig: Rig) -> float:
    """The light-to-view angle a shifted light gets: the first S4 step clear of the lens."""
    lj = rig.light_joint
    joint = rig.joints[lj]
    cam = kinematics.camera_direction_world(rig)
    s = joint_steps.first_step_at_or_above(rig, lj, rig.min_light_angle_deg)
    lo, hi = joint_steps.target_steps(joint)
    while s <= hi:
        sep = math.degrees(float(kinematics.angle_between(cam, kinematics.light_direction_world(rig, joint.steps_to_degrees(s)))))
        if sep >= rig.light.min_separation_deg:
            return sep
        s += 1
    return rig.min_light_angle_deg


def shifted_light(wi: np.ndarray, wo: np.ndarray, sep_deg: float) -> np.ndarray:
    """Light directions moved to `sep_deg` from the view, the least angle possible.

    A light near (not on) the view moves along the great circle from the view through
    it. A light exactly on the view has no preferred way; it moves in the view's φ
    plane towards the horizon (towards the normal when that would pass the horizon).
    Results stay on the upper hemisphere (θ ≤ 90°).
    """
    s = math.radians(sep_deg)
    across = wi - wo * np.sum(wi * wo, axis=1)[:, None]
    norm = np.linalg.norm(across, axis=1)
    coincident = norm < COINCIDENT_RAD
    # For coincident pairs: the horizon-ward tangent in the view's φ plane.
    theta_o = np.arccos(np.clip(wo[:, 2], -1, 1))
    phi_o = np.arctan2(wo[:, 1], wo[:, 0])
    phi_o = np.where(np.hypot(wo[:, 0], wo[:, 1]) < 1e-12, 0.0, phi_o)
    tangent = np.stack([np.cos(theta_o) * np.cos(phi_o), np.cos(theta_o) * np.sin(phi_o), -np.sin(theta_o)], axis=1)
    e = np.where(coincident[:, None], tangent, across / np.where(coincident, 1.0, norm)[:, None])
    out = np.cos(s) * wo + np.sin(s) * e
    below = out[:, 2] < -1e-12
    out[below] = (np.cos(s) * wo - np.sin(s) * e)[below]
    return out


def _directions(wi: np.ndarray, wo: np.ndarray) -> list[Directions]:
    out = []
    for a, b in zip(wi, wo):
        ti, pi = kinematics.angles(a)
        to, po = kinematics.angles(b)
        out.append(Directions(theta_i=ti, phi_i=pi, theta_o=to, phi_o=po))
    return out


def _travel(rig: Rig) -> np.ndarray:
    return np.array([rig.joints[n].target_range_deg for n in JOINT_NAMES])


def _realise(rig: Rig, model: MoveModel, poses: np.ndarray, start_steps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unwind, quantise and time a path of poses: (steps, joint degrees, move times)."""
    start_deg = joint_steps.steps_to_degrees(rig, start_steps[None, :])[0]
    steps = joint_steps.quantise(rig, unwind(model, poses, start_deg, continuous_joints(rig), _travel(rig)))
    deg = joint_steps.steps_to_degrees(rig, steps)
    return steps, deg, model.path_times(deg, start_deg)


@dataclass
class Targets:
    """What to shoot, before ordering: every pair of the product and its fate.

    Arrays are indexed by pair, light-major (the naive order); `kept` lists the pairs
    that become captures, in that order, and `poses` their joint angles (degrees).
    """

    product: schemes.Product
    policy: Policy
    light_index: np.ndarray
    view_index: np.ndarray
    requested: list[Directions]
    wi: np.ndarray  # light per pair, after the policy (sample frame)
    wo: np.ndarray
    shifted: np.ndarray  # bool per pair
    skipped: list[Dropped]
    unreachable: list[Dropped]
    kept: np.ndarray
    poses: np.ndarray


def plan_targets(rig: Rig, spec: str | schemes.Product, policy: Policy = "shift") -> Targets:
    """Steps 1 to 3: pairs, the coincidence policy and inverse kinematics."""
    if policy not in ("skip", "shift"):
        raise ValueError(f"policy must be skip or shift, got {policy!r}")
    prod = spec if isinstance(spec, schemes.Product) else schemes.product(spec)
    pairs = prod.pairs()
    nv = len(prod.view)
    light_idx = np.arange(len(pairs)) // nv
    view_idx = np.arange(len(pairs)) % nv
    wi_req = kinematics.directions(pairs[:, 0], pairs[:, 1])
    wo = kinematics.directions(pairs[:, 2], pairs[:, 3])
    requested = [Directions(theta_i=a, phi_i=b, theta_o=c, phi_o=d) for a, b, c, d in pairs.tolist()]

    sep = np.degrees(kinematics.angle_between(wi_req, wo))
    # Closer than the lamp can come: the lens clearance, or the arm's lowest target.
    too_close = sep < rig.min_light_angle_deg - 1e-9
    coincident = np.radians(sep) < COINCIDENT_RAD
    skipped: list[Dropped] = []
    keep = np.ones(len(pairs), bool)
    wi = wi_req.copy()
    if policy == "skip":
        for i in np.flatnonzero(too_close):
            skipped.append(
                Dropped(
                    light_index=int(light_idx[i]),
                    view_index=int(view_idx[i]),
                    requested=requested[i],
                    reason="coincident" if coincident[i] else "too_close_to_lens",
                    detail=f"light {sep[i]:.4f}° from the view; the lamp comes no closer than {rig.min_light_angle_deg:g}°",
                )
            )
        keep &= ~too_close
    else:
        wi[too_close] = shifted_light(wi_req[too_close], wo[too_close], shift_separation_deg(rig))

    ik = kinematics.inverse_many(rig, wi, wo)
    unreachable = [
        Dropped(
            light_index=int(light_idx[i]),
            view_index=int(view_idx[i]),
            requested=requested[i],
            reason=ik.reason[i],  # type: ignore[arg-type]
            joint=ik.joint[i],
            detail=ik.detail[i] or "",
        )
        for i in np.flatnonzero(keep & ~ik.ok)
    ]
    keep &= ik.ok
    kept = np.flatnonzero(keep)
    return Targets(
        product=prod,
        policy=policy,
        light_index=light_idx,
        view_index=view_idx,
        requested=requested,
        wi=wi,
        wo=wo,
        shifted=too_close if policy == "shift" else np.zeros(len(pairs), bool),
        skipped=skipped,
        unreachable=unreachable,
        kept=kept,
        poses=ik.joint_deg[kept],
    )


def sequence(rig: Rig, poses: np.ndarray) -> np.ndarray:
    """Step 4: the shooting order of `poses` (indices).

    The turntable is priced on its angle as the inverse kinematics chose it (the
    equivalent nearest 0°), not by its shortest turn: the cable allows only a little
    more than one turn each way, and an order built on shortest turns winds it up
    until the unwinding has to go the long way round (measured on `full`: 5 % more
    motion than this). The unwinding of step 5 still takes every wrap that pays.
    """
    model = MoveModel.from_rig(rig)
    start_deg = joint_steps.steps_to_degrees(rig, start_pose_steps(rig)[None, :])[0]
    return order_poses(model, poses, start_deg, np.zeros(len(JOINT_NAMES), bool)).order


def motion_times(rig: Rig, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 5 and 6 for poses in shooting order: (steps, joint degrees, move times)."""
    return _realise(rig, MoveModel.from_rig(rig), poses, start_pose_steps(rig))


def build_plan(rig: Rig, spec: str | schemes.Product, policy: Policy = "shift") -> Plan:
    """Plan the product `spec` (a `schemes.PRODUCTS` name or LIGHT:VIEW, resolved by
    `schemes.product`, or a `schemes.Product` resolved already) on `rig`."""
    tg = plan_targets(rig, spec, policy)
    order = sequence(rig, tg.poses)
    chosen = tg.kept[order]
    steps, deg, times = motion_times(rig, tg.poses[order])
    _, _, naive_times = motion_times(rig, tg.poses)
    start = start_pose_steps(rig)
    wi, wo, requested, prod = tg.wi, tg.wo, tg.requested, tg.product

    ach_i, ach_o = kinematics.forward_many(rig, deg)
    err = np.degrees(np.maximum(kinematics.angle_between(ach_i, wi[chosen]), kinematics.angle_between(ach_o, wo[chosen])))
    shifted_mask = tg.shifted
    light_idx, view_idx = tg.light_index, tg.view_index
    # Unmoved targets are the scheme's own numbers, not a round trip through vectors.
    # The policy moves only the light, so a shifted target keeps the requested view.
    targets = [
        Directions(theta_i=t.theta_i, phi_i=t.phi_i, theta_o=requested[i].theta_o, phi_o=requested[i].phi_o) if shifted_mask[i] else requested[i]
        for t, i in zip(_directions(wi[chosen], wo[chosen]), chosen.tolist())
    ]
    achieved = _directions(ach_i, ach_o)
    captures = []
    for k, i in enumerate(chosen.tolist()):
        captures.append(
            Capture(
                index=k,
                light_index=int(light_idx[i]),
                view_index=int(view_idx[i]),
                requested=requested[i],
                target=targets[k],
                achieved=achieved[k],
                action="shifted" if shifted_mask[i] else "none",
                angle_error_deg=float(err[k]),
                joint_deg={n: float(deg[k, c]) for c, n in enumerate(JOINT_NAMES)},
                steps={n: int(steps[k, c]) for c, n in enumerate(JOINT_NAMES)},
                move_time_s=float(times[k]),
            )
        )
    motion = float(np.sum(times))
    # The session's clock: the moves, and after each the settle, trigger, exposure and
    # hold (and any wait for the camera's buffer); card writes overlap the next moves.
    travel = np.where(times > 0, times - rig.timing.settle_s, 0.0)
    timeline = capture_timeline(travel.tolist(), ShutterTiming.from_rig(rig))
    total = timeline[-1].done_s if timeline else 0.0
    capture_time = total - motion
    return Plan(
        rig_name=rig.name,
        rig_path=str(rig.path),
        rig_sha256=rig.sha256,
        scheme=prod.name,
        light_scheme=prod.light.name,
        view_scheme=prod.view.name,
        scheme_note=prod.note,
        policy=policy,
        start_steps={n: int(start[c]) for c, n in enumerate(JOINT_NAMES)},
        captures=captures,
        skipped=tg.skipped,
        unreachable=tg.unreachable,
        motion_time_s=motion,
        naive_motion_time_s=float(np.sum(naive_times)),
        capture_time_s=capture_time,
        total_time_s=total,
        max_angle_error_deg=float(err.max()) if len(err) else 0.0,
        angle_error_bound_deg=joint_steps.half_step_error_bound_deg(rig),
    ).stamped()
