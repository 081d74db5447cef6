"""The service's wall-time estimate against measured runs of the four presets (issue 10).

Runs each preset the way a warm worker does (one process, kernels loaded by
`pipeline.warm_up`, files written) and prints `estimated_wall_time_s` (service.cost)
beside the result's own `cost.wall_time_s`, their ratio, and the worst-case bound
behind the time limits.

    python benchmarks/bench_estimate.py [--seeds 1 2]
"""

from __future__ import annotations

import argparse
import tempfile

from api_schemas import get_preset, preset_names
from runout.pipeline import run_request, warm_up
from service import cost
from service.settings import Settings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    args = parser.parse_args()
    settings = Settings()
    warm_up()
    print("| preset | seed | estimated [s] | measured [s] | estimated / measured | upper bound [s] | stopped at [s] |")
    print("|---|---|---|---|---|---|---|")
    for name in preset_names():
        for seed in args.seeds:
            body = get_preset(name).as_json()
            body["run"]["seed"] = seed
            request = type(get_preset(name)).model_validate(body)
            estimate = cost.estimate(request, settings)
            with tempfile.TemporaryDirectory() as out:
                summary = run_request(request, out)
            measured = summary["cost"]["wall_time_s"]
            print(f"| {name} | {seed} | {estimate.estimated_wall_time_s:.1f} | {measured:.1f} | "
                  f"{estimate.estimated_wall_time_s / measured:.2f} | {estimate.upper_bound_wall_time_s:.0f} | "
                  f"{summary['runout']['stopped_at_s']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
