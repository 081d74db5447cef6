"""Running the `runout` command line in a test, on a spec written to a file."""

from __future__ import annotations

import json
from pathlib import Path


def run_on_spec(root: Path, verb: str, spec: dict, *flags: str) -> Path:
    """`runout VERB ROOT/spec.json --out ROOT/out FLAGS...`, which must exit 0; the out folder."""
    from runout.interfaces.cli import main

    path, out = root / "spec.json", root / "out"
    path.write_text(json.dumps(spec))
    assert main([verb, str(path), "--out", str(out), *flags]) == 0
    return out
