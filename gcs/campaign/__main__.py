"""``auv-campaign``: robustness campaigns of in-process flights (docs/campaign.md).

    auv-campaign run SPEC.toml|NAME [--out DIR] [--runs N] [--seed N] [--workers N] [--dask ADDRESS|local] [--resume]

Writes ``DIR/batches/`` as batches finish, then ``runs.csv``, ``summary.json`` and the plots, and prints the
table. A bad argument or campaign file: one line on stderr, exit 2. Ctrl-C: the finished batches stay on disk
(``--resume`` goes on from them), exit 130.
"""
from __future__ import annotations

import datetime as _dt
import os
import signal
import sys
from pathlib import Path

from auv_common.cli import Parser, Terminated, UsageError, on_term

__all__ = ["main", "build_parser", "run_campaign"]

PROG = "auv-campaign"


def build_parser() -> Parser:
    p = Parser(prog=PROG, description="Robustness campaigns: the autopilot and the plant in one process per flight, "
               "over many perturbed worlds, on a process pool or a Dask cluster")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    r = sub.add_parser("run", help="fly a campaign")
    r.add_argument("spec", metavar="SPEC", help="campaign file (TOML) or the name of a shipped one (paper, smoke)")
    r.add_argument("--out", metavar="DIR", help="output directory (default ./campaigns/<name>-<timestamp>)")
    r.add_argument("--runs", type=int, metavar="N", help="runs per controller and group (overrides the spec)")
    r.add_argument("--seed", type=int, metavar="N", help="root seed (overrides the spec)")
    r.add_argument("--workers", type=int, metavar="N", help="worker processes (default: one per core)")
    r.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://host:port), or "
                   "'local' for a LocalCluster of --workers processes")
    r.add_argument("--resume", action="store_true", help="go on with the batches already in --out")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    return p


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run_campaign(spec, out: Path, workers: int, dask: str | None = None, resume: bool = False,
                 plots: bool = True, quiet: bool = True) -> dict:
    """Fly ``spec`` into ``out`` and write its files; returns the summary dict (figures + ``execution``)."""
    from gcs.campaign.report import plot_all, rows_sorted, summarize_campaign, table, write_csv, write_summary
    from gcs.campaign.runner import Progress, execute, load_batches
    info = execute(spec, out, workers, dask=dask, resume=resume, progress=None if quiet else Progress())
    batches = load_batches(out, spec)
    rows = rows_sorted(batches, spec)
    write_csv(rows, out / "runs.csv", spec.column_names())
    s = summarize_campaign(rows, spec)
    s["execution"] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in info.items()}
    write_summary(s, out / "summary.json")
    if plots:
        tracks = [t for b in sorted(batches) for t in batches[b]["tracks"]]
        plot_all(rows, tracks, spec, out, s)
    if not quiet:
        print(table(s))
        print(f"\n{out / 'runs.csv'}  {out / 'summary.json'}")
    return s


def main(argv: list[str] | None = None) -> int:
    from gcs.campaign.runner import CampaignError
    from gcs.campaign.spec import SpecError, load_spec
    try:
        a = build_parser().parse_args(argv)
        if a.runs is not None and a.runs < 1:
            raise UsageError(f"--runs {a.runs}: must be at least 1")
        if a.seed is not None and a.seed < 0:
            raise UsageError(f"--seed {a.seed}: must be >= 0")
        if a.workers is not None and a.workers < 1:
            raise UsageError(f"--workers {a.workers}: must be at least 1")
        spec = load_spec(a.spec, runs=a.runs, seed=a.seed)
        workers = a.workers or _cores()
        out = Path(a.out) if a.out else Path("campaigns") / f"{spec.name}-{_dt.datetime.now():%Y%m%d-%H%M%S}"
        if a.dask is not None and a.dask != "local" and "://" not in a.dask and ":" not in a.dask:
            raise UsageError(f"--dask {a.dask!r}: expected a scheduler address (tcp://HOST:PORT) or 'local'")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--out {out}: cannot create: {e.strerror or e}") from None
    except (UsageError, SpecError) as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    old = signal.signal(signal.SIGTERM, on_term)
    quiet = a.quiet
    try:
        if not quiet:
            n = spec.runs * len(spec.labels())
            print(f"{PROG}: {spec.name}: {spec.runs} runs x {len(spec.labels())} labels = {n} flights, seed {spec.seed}, "
                  f"{'dask ' + a.dask if a.dask else f'{workers} workers'}; output {out}", flush=True)
        run_campaign(spec, out, workers, dask=a.dask, resume=a.resume, plots=not a.no_plots, quiet=quiet)
        return 0
    except CampaignError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the finished batches are in {out / 'batches'} (--resume goes on)", file=sys.stderr)
        return 130
    except Terminated as t:
        print(f"{PROG}: terminated; the finished batches are in {out / 'batches'} (--resume goes on)", file=sys.stderr)
        return 128 + t.signum
    finally:
        signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())
