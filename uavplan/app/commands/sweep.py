"""``uavplan sweep``: a grid / random-scene sweep of plans (resumable, parallel)."""

from __future__ import annotations

import sys

from tqdm import tqdm

from uavplan.app.sweep import load_sweep, run_sweep


def run(args) -> int:
    spec = load_sweep(args.sweep)
    bar = tqdm(desc=f"sweep {spec.name}", unit=" plan", file=sys.stderr, disable=None)

    def set_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    try:
        res = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=bar.update,
                        on_total=set_total)
    finally:
        bar.close()
    print(f"sweep {spec.name}: {res['tasks']} plans ({res['computed']} computed, {res['reused']} reused) in "
          f"{res['wall_s']:.1f} s; wrote {res['results']} and {res['timings']}")
    return 0
