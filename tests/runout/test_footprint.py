"""runout.footprint counts without building: checked against what the run would build."""

import pytest

from engine.column import output_steps
from runout.footprint import stops


@pytest.mark.parametrize("period_s,dt_s,total", [
    (0.02, 2.9e-5, 86910), (0.05, 1e-5, 20000), (1e-9, 1e-5, 3000), (0.3, 0.01, 30), (0.011, 0.001, 100),
    (0.5, 0.1, 3), (2.0, 0.1, 10)])
def test_stop_count_bounds_the_schedule_the_collapse_fires(period_s, dt_s, total):
    built = len(output_steps(period_s, dt_s, total))
    assert built <= stops(period_s, dt_s, total) <= built + 1
