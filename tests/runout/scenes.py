"""A tiny but complete column-collapse request for end-to-end tests (runs in ~1 s; aspect ratio ~1.5)."""

import copy

TINY = {
    "scene": {
        "channel": {"length_m": 0.3, "width_m": 0.03, "height_m": 0.15, "reservoir_length_m": 0.03},
        "material": {"density_kg_m3": 2000},
        "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.004}, "count": 60},
        "contact": {
            "normal": {"stiffness_n_m": 2.0e4, "damping_n_s_m": 0.5},
            "tangential": {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.5},
            "rolling": {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.05},
            "torsion": {"stiffness_n_m": 2.0e3, "damping_n_s_m": 0.1, "friction": 0.05},
        },
        "gravity_m_s2": 9.81,
    },
    "run": {"end_time_s": 0.2, "output_interval_s": 0.05, "seed": 1,
            "settling": {"min_time_s": 0.1, "max_time_s": 1.0}},
    "outputs": ["runout", "profiles", "fields", "peaks"],
}


def tiny(**changes) -> dict:
    """A deep copy of TINY with top-level blocks updated (e.g. outputs=[...])."""
    body = copy.deepcopy(TINY)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(body.get(key), dict):
            body[key].update(value)
        else:
            body[key] = value
    return body


#: What may differ between two runs of one request done differently (in order, side by
#: side, on other workers): how long things took, and how many ran at once.
TIMINGS = frozenset({"wall_time_s", "stepping_wall_time_s", "particle_steps_per_s", "compile_time_s",
                     "parallel_runs"})


def without_timings(summary: dict, also=()) -> dict:
    """The result tree with the cost block's TIMINGS (and `also`) left out."""
    drop = TIMINGS | set(also)
    return {**summary, "cost": {k: v for k, v in summary["cost"].items() if k not in drop}}
