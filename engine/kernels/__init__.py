"""Scene-specialised numba kernels.

`load_variant(features)` returns a package compiled from the `template/` package with the
contact law, the friction flags and the threaded flag fixed as constants (a threaded
variant is written and compiled only when a scene asks for it). Each variant is written
once, the whole package, to the kernel cache directory (RUNOUT_CACHE_DIR, default
~/.cache/runout) and compiled with numba's on-disk cache, so a second process loads machine
code instead of compiling. The variant's name hashes every file it is made of, the copied
template and the contact law modules it calls (engine/contact/), because numba's cache
notices a change in a function's own file only. On import, every function's cached machine
code is loaded callees first (cache_order.py), so that a process that loads the kernels
from the cache steps bitwise as one that compiles them.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from .cache_order import load_ahead

# The threaded kernel's OpenMP threads sleep at a barrier instead of spinning: on a shared
# machine (other jobs on the cores) spinning made 2 threads 9x slower than 1 at N = 1e4,
# sleeping keeps them at par
# (docs/benchmarks.md, "Why the kernel is as it is: threads: OMP_WAIT_POLICY=PASSIVE").
# Read by libgomp when numba first loads
# it (the first parallel region), so setting it here, at import, is in time.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_TEMPLATE = Path(__file__).with_name("template")
_CONTACT = Path(__file__).parent.parent / "contact"
_FLAG = re.compile(r"^(SLIDING|ROLLING|TORSION|ROLLING_TORQUE|THREADED|MESH) = (True|False)  # FLAG$", re.M)
_LAW = re.compile(r"^from engine\.contact import \w+ as law  # LAW", re.M)
_loaded: dict[tuple, ModuleType] = {}


@dataclass(frozen=True)
class Features:
    """Which friction modes a scene needs (any contact type, pair or wall), and whether it
    steps with the threaded kernel (any thread count, the same trajectory)."""

    sliding: bool
    rolling: bool
    torsion: bool
    threaded: bool = False
    law: str = "linear"  # the contact law's tag (engine.contact.LAWS)
    # rolling as a constant directional torque (EDEM's type A) instead of the spring: no history
    rolling_torque: bool = False
    mesh: bool = False  # triangle-mesh walls (template/mesh.py)

    def __post_init__(self):
        if self.rolling and self.rolling_torque:
            raise ValueError("a variant has one rolling model: the spring (rolling) or the constant torque")

    @property
    def history_width(self) -> int:
        """Columns of a contact's history row: three springs a mode compiled in (the
        template's HISTORY_WIDTH, which it computes from its own flags)."""
        return 3 * (self.sliding + self.rolling + self.torsion)

    @property
    def tag(self) -> str:
        rolling = "R" if self.rolling else "A" if self.rolling_torque else "-"  # A: type A
        modes = ("S" if self.sliding else "-") + rolling + ("T" if self.torsion else "-")
        modes += "+mesh" if self.mesh else ""
        return modes if self.law == "linear" else f"{self.law}_{modes}"


def features_of(law, wall_law, mesh_laws=()) -> Features:
    """A friction mode is compiled in when any contact type (pair, wall, a mesh wall with a
    law of its own) uses it (a law of engine.contact; wall_law None: the walls use `law`).
    Pairs and walls share one law kind: the variant calls one law module."""
    laws = [law] + ([wall_law] if wall_law is not None else []) + list(mesh_laws)
    if len({lw.tag for lw in laws}) != 1:
        raise ValueError(f"pairs and walls must use the same contact law, got {sorted({lw.tag for lw in laws})}")
    modes = [lw.modes() for lw in laws]
    return Features(
        sliding=any(m["sliding"] for m in modes),
        rolling=any(m["rolling"] for m in modes),
        torsion=any(m["torsion"] for m in modes),
        law=law.tag,
        rolling_torque=any(m.get("rolling_torque", False) for m in modes),
    )


def history_columns(kernels: ModuleType) -> dict[str, int]:
    """Each friction mode's first column in a contact's history row, for the modes the
    kernel module compiles in (template/flags.py: T0, R0, O0)."""
    return {mode: start for mode, compiled, start in
            (("sliding", kernels.SLIDING, kernels.T0), ("rolling", kernels.ROLLING, kernels.R0),
             ("torsion", kernels.TORSION, kernels.O0))
            if compiled}


def cache_dir() -> Path:
    root = os.environ.get("RUNOUT_CACHE_DIR") or os.path.join(Path.home(), ".cache", "runout")
    return Path(root) / "kernels"


def variant_sources(features: Features, template: Path | None = None) -> dict[str, str]:
    """The variant's files, name -> text: the template package with the flags and the law
    module fixed (`template`: another copy of the package, for kernel A/B benchmarks)."""
    from engine.contact import law_module

    values = {"SLIDING": features.sliding, "ROLLING": features.rolling, "TORSION": features.torsion,
              "ROLLING_TORQUE": features.rolling_torque, "THREADED": features.threaded,
              "MESH": features.mesh}
    module = law_module(features.law).__name__.rsplit(".", 1)[1]
    sources = {}
    for path in sorted(Path(template or _TEMPLATE).glob("*.py")):
        text = _FLAG.sub(lambda m: f"{m.group(1)} = {values[m.group(1)]}  # FLAG", path.read_text())
        sources[path.name] = _LAW.sub(f"from engine.contact import {module} as law  # LAW", text)
    return sources


def variant_digest(sources: dict[str, str]) -> str:
    """Hash of every file a variant is made of: its copied sources and the contact law
    modules, which it imports rather than copies."""
    h = hashlib.sha256()
    for name, text in sorted(sources.items()):
        h.update(name.encode() + b"\0" + text.encode() + b"\0")
    for path in sorted(_CONTACT.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:12]


def load_variant(features: Features, template: Path | None = None) -> ModuleType:
    """Import (writing on first use) the kernel package specialised for these features."""
    key = (features, None if template is None else str(template))
    if key in _loaded:
        return _loaded[key]
    sources = variant_sources(features, template)
    kind = "_threaded" if features.threaded else ""
    name = f"runout_kernel_{features.tag.replace('-', 'x').replace('+', '_')}{kind}_{variant_digest(sources)}"
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / name
    if not path.exists():  # never rewrite: numba's cache is keyed on the files' mtimes
        tmp = directory / f"{name}.tmp{os.getpid()}"
        tmp.mkdir(exist_ok=True)
        for file, text in sources.items():
            (tmp / file).write_text(text)
        try:
            os.replace(tmp, path)
        except OSError:  # another process wrote it first: theirs is the same
            shutil.rmtree(tmp, ignore_errors=True)
    spec = importlib.util.spec_from_file_location(name, path / "__init__.py",
                                                  submodule_search_locations=[str(path)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    load_ahead(module)  # a cached process calls the machine code a compiling one does
    _loaded[key] = module
    return module
