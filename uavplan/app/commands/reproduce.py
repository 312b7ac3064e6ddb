"""``uavplan reproduce``: the seed paper's Figs. 3-8 as PNG + CSV."""

from __future__ import annotations

import sys
import time
from typing import Any

from tqdm import tqdm

from uavplan.app.reproduce import FIGURES, reproduce
from uavplan.errors import InputError


def run(args) -> int:
    figures = [f.strip() for f in args.figures.split(",") if f.strip()]
    unknown = [f for f in figures if f not in FIGURES]
    if not figures:
        raise InputError(f"--figures {args.figures!r}: name at least one of {','.join(FIGURES)}")
    if unknown:
        raise InputError(f"--figures {','.join(unknown)}: unknown; choose from {','.join(FIGURES)}")
    bars: dict[str, Any] = {}

    def progress(name: str, done: int, total: int) -> None:
        if name not in bars:
            bars[name] = tqdm(total=total, desc=name, unit=" plan", file=sys.stderr, disable=None)
        bar = bars[name]
        bar.n = done
        bar.refresh()

    t0 = time.perf_counter()
    try:
        summary = reproduce(args.out, figures=figures, quick=args.quick, monte_carlo_rounds=args.monte_carlo,
                            workers=args.workers, scheduler=args.scheduler, progress=progress)
    finally:
        for bar in bars.values():
            bar.close()
    for name in figures:
        info = summary.get(name + "_sweep")
        extra = f" ({info['computed']} plans computed, {info['reused']} reused)" if info else ""
        print(f"  {name}: {args.out / (name + '.png')}, {args.out / (name + '.csv')}{extra}")
    print(f"reproduce: {len(figures)} figure(s) in {time.perf_counter() - t0:.1f} s")
    return 0
