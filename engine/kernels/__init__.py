"""Scene-specialised numba kernels.

`load_variant(features)` returns a module compiled from `template.py` with the friction
flags and the threaded flag fixed as constants (a threaded variant is written and
compiled only when a scene asks for it). Each variant is written once to the kernel cache
directory (RUNOUT_CACHE_DIR, default ~/.cache/runout) and compiled with numba's on-disk
cache, so a second process loads machine code instead of compiling.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

# The threaded kernel's OpenMP threads sleep at a barrier instead of spinning: on a shared
# machine (other jobs on the cores) spinning made 2 threads 9x slower than 1 at N = 1e4,
# sleeping keeps them at par (docs/benchmarks.md). Read by libgomp when numba first loads
# it (the first parallel region), so setting it here, at import, is in time.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_TEMPLATE = Path(__file__).with_name("template.py")
_FLAG = re.compile(r"^(SLIDING|ROLLING|TORSION|THREADED) = (True|False)  # FLAG$", re.M)
_loaded: dict[tuple, ModuleType] = {}


@dataclass(frozen=True)
class Features:
    """Which friction modes a scene needs (any contact type, pair or wall), and whether it
    steps with the threaded kernel (any thread count, the same trajectory)."""

    sliding: bool
    rolling: bool
    torsion: bool
    threaded: bool = False

    @property
    def history_width(self) -> int:
        """Columns of a contact's history row: three springs a mode compiled in (the
        template's HISTORY_WIDTH, which it computes from its own flags)."""
        return 3 * (self.sliding + self.rolling + self.torsion)

    @property
    def tag(self) -> str:
        return "".join(k[0].upper() if v else "-" for k, v in
                       (("sliding", self.sliding), ("rolling", self.rolling), ("torsion", self.torsion)))


def features_of(law, wall_law) -> Features:
    """A friction mode is compiled in when any contact type (pair or wall) uses it
    (engine.contact_law.ContactLaw; wall_law None: the walls use `law`)."""
    laws = [law] + ([wall_law] if wall_law is not None else [])
    return Features(
        sliding=any(lw.sliding.active for lw in laws),
        rolling=any(lw.rolling.active for lw in laws),
        torsion=any(lw.torsion.active for lw in laws),
    )


def history_columns(kernels: ModuleType) -> dict[str, int]:
    """Each friction mode's first column in a contact's history row, for the modes the
    kernel module compiles in (template.py: T0, R0, O0)."""
    return {mode: start for mode, compiled, start in
            (("sliding", kernels.SLIDING, kernels.T0), ("rolling", kernels.ROLLING, kernels.R0),
             ("torsion", kernels.TORSION, kernels.O0))
            if compiled}


def cache_dir() -> Path:
    root = os.environ.get("RUNOUT_CACHE_DIR") or os.path.join(Path.home(), ".cache", "runout")
    return Path(root) / "kernels"


def variant_source(features: Features) -> str:
    values = {"SLIDING": features.sliding, "ROLLING": features.rolling, "TORSION": features.torsion,
              "THREADED": features.threaded}
    source = _TEMPLATE.read_text()
    return _FLAG.sub(lambda m: f"{m.group(1)} = {values[m.group(1)]}  # FLAG", source)


def load_variant(features: Features) -> ModuleType:
    """Import (writing on first use) the kernel module specialised for these features."""
    key = (features.sliding, features.rolling, features.torsion, features.threaded)
    if key in _loaded:
        return _loaded[key]
    source = variant_source(features)
    digest = hashlib.sha256(source.encode()).hexdigest()[:12]
    kind = "_threaded" if features.threaded else ""
    name = f"runout_kernel_{features.tag.replace('-', 'x')}{kind}_{digest}"
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.py"
    if not path.exists():  # never rewrite: numba's cache is keyed on the file's mtime
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _loaded[key] = module
    return module
