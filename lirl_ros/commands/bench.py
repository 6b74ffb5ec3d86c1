"""`lirl bench table2`: the paper's Table II sweep with progress, resumable, with table and plot."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from lirl_ros.commands import CommandError, fit_options


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="reproduce the paper's experiments")
    kinds = bench.add_subparsers(dest="bench", required=True, metavar="BENCH")
    table = kinds.add_parser(
        "table2",
        help="Table II: EVD against sample size on 32x32 objectworlds",
        description=(
            "Runs every (row, sample size, world) not already in OUT/table2.csv, then writes "
            "OUT/table2.md (means beside the paper's) and OUT/figure3.png."
        ),
    )
    table.add_argument(
        "--rows",
        default="lirl:0.1,lirl:0.3,lirl:0.5,gpirl,maxent",
        help="comma-separated rows, e.g. lirl:0.3,gpirl,maxent,sal:0.5 or 'all'",
    )
    table.add_argument("--sizes", default="10,20,40,80,160,320,640")
    table.add_argument("--runs", type=int, default=8, help="worlds per cell (seeds 0..runs-1)")
    table.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="first world seed (default 0; e.g. 8 with --runs 16 for worlds held out of Table II)",
    )
    table.add_argument("--workers", type=int, default=2, help="processes (default: both cores)")
    table.add_argument("--cluster", default=None, metavar="ADDRESS",
                       help="run the fits on an existing Dask distributed cluster instead of a "
                       "process pool, e.g. tcp://127.0.0.1:8786 (its workers need lirl_ros; "
                       "--workers is then unused)")
    table.add_argument("--out", type=Path, default=Path("docs/results"))
    table.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="ALGORITHM.KEY=VALUE",
        help="algorithm option, e.g. lirl.max_inducing=256 (repeatable)",
    )
    table.add_argument("--fresh", action="store_true", help="ignore finished runs in the CSV")
    table.set_defaults(handler=cmd_table2)
    active = kinds.add_parser(
        "active",
        help="active demonstration requests against random starts (EVD against demonstrations)",
        description=(
            "Runs the learner's core loop without DDS: OnlineLearner refits every --refit-every "
            "demonstrations and the request policy picks where the next ones start. Every "
            "(world, policy) not already in OUT/active_<world>.csv runs; then OUT/"
            "active_<world>.md (mean EVD with 95%% bands, the target check, the request's cost "
            "per refit) and OUT/active_<world>.png."
        ),
    )
    active.add_argument("--world", choices=("objectworld", "map"), default="objectworld")
    active.add_argument("--size", type=int, default=32)
    active.add_argument("--map-kind", default="rooms")
    active.add_argument("--runs", type=int, default=16, help="worlds (seeds 0..runs-1)")
    active.add_argument("--policies", default="visit,start,random",
                        help="comma-separated request policies: visit, start, random, "
                             "visit+random (visit with half its requests uniform)")
    active.add_argument("--negative-fraction", type=float, default=0.3)
    active.add_argument("--length", type=int, default=None,
                        help="steps per demonstration (default 8; 40 on a map)")
    active.add_argument("--refit-every", type=int, default=4)
    active.add_argument("--max-demos", type=int, default=80)
    active.add_argument("--spread", type=int, default=3)
    active.add_argument("--horizon", type=int, default=0)
    active.add_argument("--workers", type=int, default=2)
    active.add_argument("--out", type=Path, default=Path("docs/results/active"))
    active.add_argument("--fresh", action="store_true", help="ignore finished runs in the CSV")
    active.set_defaults(handler=cmd_active)


def _options(pairs: list[str]) -> dict[str, dict]:
    """ALGORITHM.KEY=VALUE pairs to {algorithm: {key: value}}."""
    options: dict[str, dict] = {}
    for pair in pairs:
        algorithm, dot, rest = pair.partition(".")
        if not dot or not rest:
            raise CommandError(f"--option expects ALGORITHM.KEY=VALUE, got {pair!r}")
        options.setdefault(algorithm, {}).update(fit_options([rest], algorithm))
    return options


def check_cluster(address: str | None) -> None:
    """CommandError unless Dask distributed is importable (only asked with --cluster)."""
    if address is None:
        return
    try:
        import distributed  # noqa: F401
    except ImportError as error:
        raise CommandError(
            "--cluster needs Dask distributed: pip install dask distributed (the pinned "
            "versions: pip install -r requirements.lock, or bash scripts/bootstrap.sh)"
        ) from error


def cmd_table2(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from lirl_ros.core.algorithms.registry import ALGORITHMS
    from lirl_ros.runs import table2

    specs = table2.DEFAULT_ROWS if args.rows == "all" else args.rows.split(",")
    try:
        rows = table2.parse_rows(specs)
        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError as error:
        raise CommandError(str(error)) from error
    unknown = sorted({row.algorithm for row in rows} - set(ALGORITHMS))
    if unknown:
        raise CommandError(f"unknown algorithm(s) {', '.join(unknown)}")
    if any(size <= 0 for size in sizes) or args.runs <= 0:
        raise CommandError("--sizes and --runs must be positive")
    if args.first_seed < 0:
        raise CommandError("--first-seed must be non-negative")
    seeds = range(args.first_seed, args.first_seed + args.runs)
    check_cluster(args.cluster)
    csv_path = args.out / "table2.csv"
    if args.fresh and csv_path.exists():
        csv_path.unlink()
    bar: list = []

    def progress(step: int) -> None:
        if not bar:
            bar.append(tqdm(total=step, unit="fit", desc="table2", file=sys.stderr, smoothing=0.05))
        else:
            bar[0].update(1)

    try:
        table2.run_sweep(
            rows, sizes, seeds, csv_path, args.workers, _options(args.option), progress,
            cluster=args.cluster,
        )
    except table2.ClusterError as error:
        raise CommandError(str(error)) from error
    if bar:
        bar[0].close()
    wanted = {row.key for row in rows}
    records = [
        r for r in table2.read_results(csv_path)
        if r["row"] in wanted and int(r["sample_size"]) in sizes and int(r["seed"]) in seeds
    ]
    all_records = table2.read_results(csv_path)
    command = "lirl bench table2 " + " ".join(shlex.quote(a) for a in sys.argv[3:])
    text = table2.write_markdown(all_records, args.out / "table2.md", command.strip())
    table2.plot_figure3(all_records, args.out / "figure3.png")
    print(text)
    print(
        f"{len(records)} runs for these rows; wrote {csv_path}, {args.out / 'table2.md'}, "
        f"{args.out / 'figure3.png'}"
    )
    return 0


def cmd_active(args: argparse.Namespace) -> int:
    from lirl_ros.runs import active

    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    if not policies or any(p not in active.BENCH_POLICIES for p in policies):
        raise CommandError(f"--policies takes {', '.join(active.BENCH_POLICIES)}, "
                           f"got {args.policies!r}")
    if min(args.runs, args.refit_every, args.max_demos, args.workers) <= 0:
        raise CommandError("--runs, --refit-every, --max-demos and --workers must be positive")
    if not 0.0 <= args.negative_fraction < 1.0:
        raise CommandError("--negative-fraction must lie in [0, 1)")
    length = args.length if args.length is not None else (40 if args.world == "map" else 8)
    config = active.ActiveConfig(
        world=args.world, size=args.size, map_kind=args.map_kind,
        negative_fraction=args.negative_fraction, length=length,
        refit_every=args.refit_every, max_demos=args.max_demos, spread=args.spread,
        horizon=args.horizon,
    )
    name = f"active_{args.world}"
    csv_path = args.out / f"{name}.csv"
    if args.fresh and csv_path.exists():
        csv_path.unlink()

    def progress(done: int, total: int) -> None:
        print(f"\r{name}: {done}/{total} runs", end="" if done < total else "\n",
              file=sys.stderr, flush=True)

    rows = active.run_active(config, range(args.runs), policies, csv_path, args.workers,
                             progress)
    command = "lirl bench active " + " ".join(shlex.quote(a) for a in sys.argv[3:])
    text = active.write_markdown(rows, args.out / f"{name}.md", config, command.strip())
    active.write_plot(rows, args.out / f"{name}.png",
                      f"Active requests, {args.size}x{args.size} {args.world}")
    print(text)
    print(f"wrote {csv_path}, {args.out / (name + '.md')}, {args.out / (name + '.png')}")
    return 0
