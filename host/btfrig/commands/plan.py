"""`btfrig plan`: a sampling product to an ordered plan of joint step targets."""

from __future__ import annotations

import argparse
import json
import sys

from btfrig.errors import BtfrigError
from btfrig.rig import DEFAULT_RIG_PATH

SUMMARY_KEYS_HELP = (
    "captures, skipped, shifted, unreachable (counts), motion_time_s, naive_motion_time_s, "
    "motion_time_ratio, capture_time_s, total_time_s, max_angle_error_deg, angle_error_bound_deg"
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a BTF acquisition: directions -> joint steps, ordered for least motion time",
        description=__doc__,
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--scheme", metavar="PRODUCT",
                      help="full, btf-a, btf-b, btf-c, btf-r, or LIGHT:VIEW (ubo81, azari22, filipA, filipB or a scheme .yaml)")
    what.add_argument("--from-study", metavar="REPORT_DIR",
                      help="the sampling a `btfrig study` report chose (for BTF-R also the processing's texture size)")
    p.add_argument("--rig", default=None, metavar="FILE", help=f"rig file (default: {DEFAULT_RIG_PATH})")
    p.add_argument("--policy", choices=("skip", "shift"), default="shift",
                   help="light on the lens (coincident pairs): drop them, or move the light to the nearest reachable direction (default)")
    p.add_argument("--out", metavar="plan.yaml", help="write the plan file here (atomically)")
    p.add_argument("--plot", metavar="plan.png", help="draw the light and view directions on the hemisphere (.png, .svg or .pdf)")
    p.add_argument("--json", action="store_true", help=f"print one JSON object: {SUMMARY_KEYS_HELP}")
    p.set_defaults(func=run)


def plan_from_study(rig, report_dir: str, policy: str):
    """The plan of the sampling a study report chose; for a reduced texture resolution
    the plan also asks processing for the smaller texture (`Plan.processing`)."""
    from btfrig.planning.plan_file import Processing
    from btfrig.planning.planner import build_plan
    from btfrig.processing.pipeline import DEFAULT_SIZE, DEFAULT_TILE_SIZE
    from btfrig.study.report import load_report

    report = load_report(report_dir)
    chosen = report["chosen"]
    plan = build_plan(rig, chosen["product"], policy)
    plan.scheme_note = (f"chosen by the sampling study {report_dir} ({chosen['name']}); " + plan.scheme_note).strip()
    factor = int(chosen.get("texture_factor", 1))
    if factor > 1:
        plan.processing = Processing(size=DEFAULT_SIZE // factor, tile_size=DEFAULT_TILE_SIZE // factor,
                                     reason=f"{chosen['name']} of the sampling study {report_dir}: the texture "
                                            f"resolution divided by {factor} showed no visible difference")
    return plan.stamped()


def run(args: argparse.Namespace) -> int:
    # Imported here so `btfrig --help` stays quick.
    from btfrig.planning.plan_file import save_plan
    from btfrig.planning.plan_plot import plot_format, plot_plan
    from btfrig.planning.planner import build_plan
    from btfrig.rig import load_rig

    try:
        if args.plot:
            plot_format(args.plot)  # refuse a bad --plot before any work is done
        rig = load_rig(args.rig)
        if args.from_study:
            plan = plan_from_study(rig, args.from_study, args.policy)
        else:
            plan = build_plan(rig, args.scheme, args.policy)
        if args.out:
            save_plan(plan, args.out)
        if args.plot:
            plot_plan(plan, args.plot)
    except BtfrigError as exc:
        reason = " ".join(str(exc).split())
        print(f"btfrig plan: error: {reason}", file=sys.stderr)
        return 1
    except OSError as exc:  # --out / --plot somewhere unwritable
        print(f"btfrig plan: error: cannot write {exc.filename or 'output'}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    summary = plan.summary()
    if plan.processing:
        summary["processing"] = plan.processing.model_dump()
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{summary['scheme']} ({summary['policy']}): {summary['captures']} captures, "
            f"{summary['shifted']} shifted, {summary['skipped']} skipped, {summary['unreachable']} unreachable\n"
            f"motion {summary['motion_time_s'] / 60:.1f} min (naive order {summary['naive_motion_time_s'] / 60:.1f} min), "
            f"total with exposures {summary['total_time_s'] / 3600:.2f} h\n"
            f"largest direction error {summary['max_angle_error_deg']:.4f}° (half a microstep per joint allows "
            f"{summary['angle_error_bound_deg']:.4f}°)"
            + (f"\nprocessing: textures {plan.processing.size}², tiles {plan.processing.tile_size}² "
               f"({plan.processing.reason})" if plan.processing else "")
            + (f"\nplan written to {args.out}" if args.out else "")
        )
    return 0
