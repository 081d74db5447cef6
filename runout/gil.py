"""A short GIL switch interval while a helper thread works beside the step loop.

The engine's step loop (`advance`) releases the GIL, so a helper thread (the plots'
import, the observers' measurements) runs on a free core meanwhile. Each time the loop
returns to Python it must get the GIL back from the helper, and CPython hands it over only
after the switch interval, 5 ms by default: with one return every few milliseconds the
run would wait for the helper about as long as it steps
(docs/benchmarks.md, "Why the product path is as it is: the GIL's switch interval").
Several helpers may overlap, so the interval is shortened while any holds it and restored
when the last lets go.
"""

from __future__ import annotations

import sys
import threading

#: The switch interval while a helper runs (Python's default: 5 ms).
HELPER_SWITCH_INTERVAL_S = 1e-4

_lock = threading.Lock()
_holders = 0
_saved_interval_s = 0.0


def shorten_switch_interval() -> None:
    """Hold the short interval (pair with one `restore_switch_interval`)."""
    global _holders, _saved_interval_s
    with _lock:
        if _holders == 0:
            _saved_interval_s = sys.getswitchinterval()
            sys.setswitchinterval(HELPER_SWITCH_INTERVAL_S)
        _holders += 1


def restore_switch_interval() -> None:
    """Let go of the short interval; the last holder puts the earlier one back."""
    global _holders
    with _lock:
        if _holders == 0:
            return
        _holders -= 1
        if _holders == 0:
            sys.setswitchinterval(_saved_interval_s)
