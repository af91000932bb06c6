"""python -m firmware_py.design: design the PID and LQR gains and write the gains file.

    python -m firmware_py.design --out gains.toml     # paper models -> gains.toml
    python -m firmware_py.design --install            # ... -> the packaged firmware_py/config/data/gains.toml
    python -m firmware_py.design --from-sitl --out sitl-gains.toml
    python -m firmware_py.design --json --no-write    # the design document on stdout
    python -m firmware_py.design --report --plots figs

Where the gains go is always said: ``--out FILE``, ``--install`` or ``--no-write``; ``--json`` or ``--report``
alone write no gains file. With none of these the tool refuses at once (exit 2) instead of dropping a file into
the working directory.

Exit status: 0 designed (and written); 1 the design misses the acceptance (nothing written unless
--force); 2 bad arguments, models unavailable or the file cannot be written (one-line message).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from auv_common.cli import Parser, add_version, parse

PROG = "python -m firmware_py.design"


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Offline PID and LQR gain design (python-control) for the AUV autopilot.")
    p.add_argument("--from-sitl", action="store_true",
                   help="design on the plant's linearization (sitl.linearize) instead of the paper's models")
    p.add_argument("--u0", type=float, default=None,
                   help="operating surge speed of the plant's linearization, m/s (with --from-sitl; default 0.8)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--out", metavar="FILE", default=None,
                       help="gains file to write (one of --out, --install, --no-write is needed, unless --json or "
                            "--report: then no gains file is written)")
    where.add_argument("--install", action="store_true",
                       help="write the packaged gains file the autopilot loads by default")
    where.add_argument("--no-write", action="store_true", help="write no gains file")
    p.add_argument("--json", action="store_true", help="print the design document (JSON) on stdout")
    p.add_argument("--report", action="store_true",
                   help="print a readable table and write Bode/step PNGs (into --plots, default ./design-plots)")
    p.add_argument("--plots", metavar="DIR", default=None, help="directory for the Bode and step-response PNGs")
    p.add_argument("--force", action="store_true", help="write the gains file even if the acceptance fails")
    p.add_argument("--no-cross-check", action="store_true",
                   help="skip evaluating the gains on the other model (plant linearization or paper)")
    add_version(p)
    return p


def _fail(msg: str, code: int = 2) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    args = parse(_parser(), argv)
    if args.u0 is not None:
        if not args.from_sitl:
            return _fail("--u0 needs --from-sitl (the paper's models are linearized at u0 = 0.8 m/s)")
        if not (math.isfinite(args.u0) and 0.05 <= args.u0 <= 3.0):
            return _fail(f"--u0 {args.u0:g}: must be between 0.05 and 3 m/s")
    u0 = 0.8 if args.u0 is None else args.u0
    if args.plots is not None and not args.plots.strip():
        return _fail("--plots: empty directory name")
    if args.out is not None and not args.out.strip():
        return _fail("--out: empty file name")
    if args.out is None and not (args.install or args.no_write):
        if not (args.json or args.report):
            return _fail("where should the gains go? give --out FILE, --install (the packaged file the autopilot "
                         "loads) or --no-write (with --json or --report to see the design)")
        args.no_write = True            # a design document or report asked for, no gains file

    # outputs are checked before the design runs, so a typo fails at once and nothing is half written
    plots_dir = args.plots if args.plots is not None else ("design-plots" if args.report else None)
    if plots_dir is not None:
        try:
            Path(plots_dir).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            return _fail(f"--plots {plots_dir}: cannot create the directory: {e.strerror or e}")
    if not args.no_write and not args.install:
        out_dir = Path(args.out).parent
        if not out_dir.is_dir():
            return _fail(f"cannot write {args.out}: directory {out_dir} does not exist")

    from . import DesignError, ModelError, installed_gains_path, run_design, to_json, write_gains
    try:
        result = run_design("sitl" if args.from_sitl else "paper", u0=u0, cross_check=not args.no_cross_check)
    except (ModelError, DesignError) as e:
        return _fail(str(e))

    if args.json:
        print(json.dumps(to_json(result), indent=1, allow_nan=False))
    if args.report:
        from .report import table
        print(table(result), file=sys.stderr if args.json else sys.stdout)
    if plots_dir is not None:
        from .report import write_plots
        try:
            paths = write_plots(result, plots_dir)
        except OSError as e:
            return _fail(f"--plots {plots_dir}: {e.strerror or e}")
        print(f"wrote {len(paths)} plots into {plots_dir}", file=sys.stderr)

    status = "PASS" if result.passed else "FAIL"
    if not result.passed:
        print(f"{PROG}: acceptance FAIL: {'; '.join(result.failures)}", file=sys.stderr)
    if args.no_write:
        return 0 if result.passed else 1
    if not result.passed and not args.force:
        print(f"{PROG}: no gains file written (use --force to write it anyway)", file=sys.stderr)
        return 1
    path = installed_gains_path() if args.install else Path(args.out)
    try:
        write_gains(result, path)
    except OSError as e:
        return _fail(f"cannot write {path}: {e.strerror or e}")
    except ValueError as e:          # GainsError from the gains-file writer's own validation
        return _fail(str(e))
    print(f"wrote {path} (models: {result.models.source}; acceptance {status})", file=sys.stderr)
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
