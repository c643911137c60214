"""tandem-sweep: plan every variant of a sweep spec on Ray, one Parquet row per variant.

tandem-sweep examples/sweep_layout.json -o layout.parquet --map layout.png
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from service.settings import Settings

from .results import Results, ResultsError
from .spec import MAX_VARIANTS, SpecError, load_spec
from .variant import SweepRun


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tandem-sweep", description=__doc__.splitlines()[0])
    parser.add_argument("spec", type=Path, help="sweep spec JSON: {request, vary, modes}")
    parser.add_argument("-o", "--output", type=Path, required=True, help="results (Parquet)")
    parser.add_argument(
        "--address",
        help="join this Ray cluster (ray start --head prints it; default $RAY_ADDRESS); "
        "without either, start Ray on this machine",
    )
    parser.add_argument(
        "--workers", type=int, help="variants planned at once (default: every CPU of Ray)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="complete an interrupted run's output"
    )
    parser.add_argument("--map", type=Path, metavar="PNG", help="draw the feasibility map here")
    parser.add_argument(
        "--html", type=Path, metavar="FILE", help="write the map as a page (hover: each variant)"
    )
    parser.add_argument("--batch", type=int, default=64, help="rows per written batch (default 64)")
    parser.add_argument(
        "--max-variants", type=int, default=MAX_VARIANTS, help="refuse larger sweeps"
    )
    return parser


def _figures(args: argparse.Namespace, table, sweep) -> None:
    if args.map or args.html:
        from .figure import write_map, write_map_page

        if args.map:
            write_map(table, sweep, args.map)
            print(f"wrote {args.map}", file=sys.stderr)
        if args.html:
            write_map_page(table, sweep, args.html)
            print(f"wrote {args.html}", file=sys.stderr)


def _plan_missing(args: argparse.Namespace, results: Results, settings: Settings) -> SweepRun:
    """The missing variants planned on Ray (not started when none is missing)."""
    if not results.missing():
        return SweepRun(skipped=results.sweep.count)
    from .engine import QUEUED, run_variants, start_ray

    address = args.address or os.environ.get("RAY_ADDRESS") or None  # ray.init's own default
    try:
        concurrency = start_ray(address, args.workers)
    except ConnectionError as error:
        raise SystemExit(
            f"tandem-sweep: {error}. A cluster started by `ray start` asks for its token "
            "(Ray's default): set RAY_AUTH_MODE=token, with the head's ~/.ray/auth_token "
            "here too (or RAY_AUTH_TOKEN)"
        ) from None
    # On a cluster with more CPUs than --workers, queued variants would run at once too.
    queued = 0 if address and args.workers else QUEUED
    return run_variants(
        results, settings.plan_limits(), settings.deadline, concurrency, queued=queued
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print("--workers: at least 1", file=sys.stderr)
        return 2
    settings = Settings.from_env()
    try:
        sweep = load_spec(args.spec, settings.plan_limits(), args.max_variants)
        results = Results(args.output, sweep, args.resume, max(1, args.batch))
    except (SpecError, ResultsError) as error:
        print(f"invalid sweep: {error}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    try:
        run = _plan_missing(args, results, settings)
    except KeyboardInterrupt:
        print(
            f"interrupted: {len(results.done)} of {sweep.count} variants stored; --resume goes on",
            file=sys.stderr,
        )
        return 130
    table = results.finish()
    elapsed = time.perf_counter() - started
    statuses = ", ".join(f"{n} {status}" for status, n in sorted(run.statuses.items()))
    print(
        f"{sweep.count} variants in {args.output}: planned {run.planned} ({statuses or 'none'}), "
        f"{run.skipped} already stored; {elapsed:.1f} s on {run.workers} worker"
        + ("" if run.workers == 1 else "s"),
        file=sys.stderr,
    )
    _figures(args, table, sweep)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
