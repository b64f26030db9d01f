"""``granflow continuum run CASE --closure closure.json --samples N --seed S``: the closure's
uncertainty carried through a continuum run (workflows.ensemble). Without --samples the
command is the plain continuum run."""
from __future__ import annotations

import sys


def extend(run_parser) -> None:
    plain = run_parser.get_default("handler")
    run_parser.add_argument("--samples", type=int, default=0,
                            help="with --closure: also run N closures drawn from its calibrated distribution "
                                 "and write the spread (DIR/ensemble.json, DIR/ensemble.h5)")
    run_parser.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    run_parser.add_argument("--workers", type=int, default=2, help="runs at a time for --samples (default 2)")
    run_parser.add_argument("--executor", choices=("local", "dask"), default="local",
                            help="executor of the --samples runs, as for campaigns")
    run_parser.add_argument("--scheduler", help="dask only: address of a running scheduler")

    def handler(args):
        if not args.samples:
            return plain(args)
        from workflows.ensemble import run_ensemble, spread_lines

        if args.closure is None:
            raise ValueError("--samples needs --closure closure.json (the distribution to draw from)")
        if args.samples < 2:
            raise ValueError(f"--samples = {args.samples} is not allowed: expected at least 2 (or 0: no samples)")
        result = run_ensemble(args.case, args.closure, args.out, samples=args.samples, seed=args.seed,
                              workers=args.workers, executor=args.executor, address=args.scheduler,
                              log=lambda m: print(m, file=sys.stderr, flush=True))
        for line in spread_lines(result):
            print(line)
        return 0

    run_parser.set_defaults(handler=handler)
