"""What the service benchmarks share: a free loopback port and a tiny scene (the tests'
tiny_request, kept here so a benchmark needs no test helpers)."""

from __future__ import annotations

import socket


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tiny_request(seed: int = 1, outputs: tuple[str, ...] = ("runout", "profiles", "fields", "peaks")) -> dict:
    """30 grains in a small channel, 0.1 s of collapse: about a second once compiled."""
    return {
        "scene": {
            "channel": {"length_m": 0.3, "width_m": 0.04, "height_m": 0.12, "reservoir_length_m": 0.05},
            "material": {"density_kg_m3": 2000},
            "particles": {"psd": {"kind": "monodisperse", "radius_m": 0.005}, "count": 30},
            "contact": {"normal": {"stiffness_n_m": 2e3, "damping_n_s_m": 0.2},
                        "tangential": {"stiffness_n_m": 2e2, "damping_n_s_m": 0.02, "friction": 0.5}},
            "gravity_m_s2": 9.81,
        },
        "run": {"end_time_s": 0.1, "output_interval_s": 0.02, "seed": seed,
                "settling": {"min_time_s": 0.05, "max_time_s": 0.2}},
        "outputs": list(outputs),
    }
