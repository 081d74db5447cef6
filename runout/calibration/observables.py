"""What a calibration reads from one run: its observables from the result.json tree.

`extract(summary)` is the one place that knows where each observable lives:

- `runout_m`: runout.final_m (L at 95 % of the mass at the end of the run);
- `front_m`: runout.front_final_m (the connected front);
- `deposit_height_at_back_wall_m`: profiles.deposit_height_at_back_wall_m;
- `collapse_time_s`: the first time L(t) reaches 95 % of its final value, linearly
  interpolated between outputs (runout.time_s, runout.length_m);
- `final_profile`: the final free surface, {"y_m": [...], "height_m": [...]} (profiles.y_m,
  profiles.final_height_m), read at a measurement's y_m by `profile_at`.

Also the prediction's quantities (`PREDICTED`): run-out, front, deposit height, the peaks and
the settled column's aspect ratio.
"""

from __future__ import annotations

import math

import numpy as np

#: Fraction of the final run-out that marks the end of the collapse (collapse_time_s).
COLLAPSE_FRACTION = 0.95


def _finite(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def collapse_time_s(time_s, length_m, fraction: float = COLLAPSE_FRACTION) -> float | None:
    """When L(t) first reaches `fraction` of its last value (linear between samples)."""
    t = np.asarray(time_s, dtype=float)
    ell = np.asarray(length_m, dtype=float)
    if t.size == 0 or not np.isfinite(ell[-1]):
        return None
    target = fraction * ell[-1]
    above = np.nonzero(ell >= target)[0]
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(t[0])
    t0, t1, l0, l1 = t[i - 1], t[i], ell[i - 1], ell[i]
    return float(t0 + (t1 - t0) * (target - l0) / (l1 - l0)) if l1 > l0 else float(t1)


def extract(summary: dict) -> dict:
    """The calibration observables of one run's result.json tree (None where absent)."""
    ro = summary.get("runout") or {}
    prof = summary.get("profiles") or {}
    out = {"runout_m": _finite(ro.get("final_m")), "front_m": _finite(ro.get("front_final_m")),
           "deposit_height_at_back_wall_m": _finite(prof.get("deposit_height_at_back_wall_m")),
           "collapse_time_s": collapse_time_s(ro.get("time_s") or [], ro.get("length_m") or [])}
    if prof.get("y_m") and prof.get("final_height_m"):
        out["final_profile"] = {"y_m": [float(y) for y in prof["y_m"]],
                                "height_m": [float(h) for h in prof["final_height_m"]]}
    else:
        out["final_profile"] = None
    return out


def profile_at(profile: dict | None, y_m) -> list[float] | None:
    """A run's final profile read at the measured positions (linear between bin centres;
    0 beyond the last bin, the bin's height before the first)."""
    if profile is None:
        return None
    return [float(v) for v in np.interp(np.asarray(y_m, float), profile["y_m"], profile["height_m"],
                                        right=0.0)]


#: name -> (unit, reader of a result.json tree): what `runout predict` reports.
PREDICTED = {
    "runout_m": ("m", lambda s: _finite((s.get("runout") or {}).get("final_m"))),
    "front_m": ("m", lambda s: _finite((s.get("runout") or {}).get("front_final_m"))),
    "deposit_height_at_back_wall_m": ("m", lambda s: _finite((s.get("profiles") or {}).get(
        "deposit_height_at_back_wall_m"))),
    "peak_vy_m_s": ("m/s", lambda s: _finite(((s.get("peaks") or {}).get("vy") or {}).get("value_m_s"))),
    "peak_vz_m_s": ("m/s", lambda s: _finite(((s.get("peaks") or {}).get("vz") or {}).get("value_m_s"))),
    "aspect_ratio": ("", lambda s: _finite((s.get("column") or {}).get("aspect_ratio"))),
}


def predicted_quantities(summary: dict) -> dict[str, float | None]:
    return {name: read(summary) for name, (_, read) in PREDICTED.items()}
