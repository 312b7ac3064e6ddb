"""``uavplan export``: one mission format of a plan, with the export options."""

from __future__ import annotations

import json

from mission_io.export import make_export, render
from uavplan.app.options import check_output_file, export_options, launch_heading
from uavplan.app.summary import export_summary
from uavplan.optimise.result import read_result
from uavplan.output import write_file_atomically


def run(args) -> int:
    check_output_file(args.output, args.force)
    plan_data = read_result(args.result)
    doc = json.loads(args.result.read_text(encoding="utf-8"))
    exp = make_export(plan_data, **export_options(args),
                      launch_heading_deg=launch_heading(plan_data.scenario, args))
    write_file_atomically(args.output, render(args.format, exp, plan_data, doc), force=args.force)
    print("\n".join(export_summary(exp, plan_data.scenario)))
    print(f"  wrote {args.output} ({args.format})")
    return 0
