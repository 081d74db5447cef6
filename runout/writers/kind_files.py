"""The files of a bench-test scene's run: result.h5 and result.json (written last).

result.h5, after the H5MD conventions of runout.writers.h5md:
    /                        attrs: request, summary (JSON), description
    /h5md/...                creator, units (SI)
    /observables/<name>/{time, value}   the kind's series (run-out radius, height, discharged mass)
    /particles/all/{position, velocity}/value (1, N, 3) at the end; radius, mass (N,);
                             parked (N,) uint8: taken out of the run (discharged or lost)
    /walls/<name>/{vertices (V, 3), triangles (T, 3)}   the mesh walls at the end, in metres
    /fields/regions/<name>/{solid_fraction (nx, ny, nz), velocity_m_s (nx, ny, nz, 3), low_m, high_m}
                             equipment: each region's cell averages over its window
    /fields/deposit/{height_m (nx, ny), x_m, y_m}   equipment: the deposit's height over the grid
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .atomic import atomic_write
from .h5md import _write_h5md_header, set_units
from .jsonable import dumps_json
from .result_json import write_result_json

RESULT_H5 = "result.h5"
RESULT_JSON = "result.json"
SERIES = {"runout_radius_series_m": ("runout_radius", "m"), "height_series_m": ("height", "m"),
          "discharged_kg": ("discharged_mass", "kg")}


def write_kind_files(out_dir: Path, summary: dict, outcome) -> dict[str, str]:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / RESULT_JSON).unlink(missing_ok=True)  # an earlier attempt's must not vouch for these files
    atomic_write(out_dir / RESULT_H5, lambda path: _write_h5(path, summary, outcome))
    write_result_json(out_dir / RESULT_JSON, summary)
    return {"result_h5": RESULT_H5, "result_json": RESULT_JSON}


def _write_h5(path: Path, summary: dict, outcome) -> None:
    sim = outcome.sim
    block = next(summary[name] for name in ("heap", "discharge", "drum", "equipment") if summary.get(name))
    with h5py.File(path, "w") as root:
        _write_h5md_header(root)
        root.attrs["request"] = json.dumps(summary["request"])
        root.attrs["summary"] = dumps_json(summary)
        root.attrs["description"] = f"runout {summary['scene_kind']} run: the final state, the series and the walls"
        obs = root.create_group("observables")
        time_s = np.asarray(block.get("time_s", []), dtype=np.float64)
        for key, (name, unit) in SERIES.items():
            if key in block and len(block[key]) == len(time_s):
                group = obs.create_group(name)
                set_units(group.create_dataset("time", data=time_s), "s")
                set_units(group.create_dataset("value", data=np.asarray(block[key], dtype=np.float64)), unit)
        parts = root.create_group("particles/all")
        for name, data, unit in (("position", sim.pos, "m"), ("velocity", sim.vel, "m s-1")):
            group = parts.create_group(name)
            set_units(group.create_dataset("value", data=np.asarray(data)[None], compression="gzip"), unit)
            set_units(group.create_dataset("time", data=np.array([sim.time_s])), "s")
        set_units(parts.create_dataset("radius", data=sim.rad), "m")
        set_units(parts.create_dataset("mass", data=sim.mass), "kg")
        parts.create_dataset("parked", data=sim.parked.astype(np.uint8))
        walls = root.create_group("walls")
        for mesh, tri in _placed(sim):
            group = walls.create_group(mesh)
            vertices, triangles = tri
            set_units(group.create_dataset("vertices", data=vertices), "m")
            group.create_dataset("triangles", data=triangles)
        _write_arrays(root, outcome.arrays)


def _write_arrays(root, arrays: dict) -> None:
    """A kind's arrays (engine.scenes.base.SceneKind.arrays) under /fields."""
    for path, named in arrays.items():
        group = root.require_group(f"fields/{path}")
        for name, data in named.items():
            dataset = group.create_dataset(name, data=np.asarray(data, dtype=np.float64))
            if name.endswith("_m"):
                set_units(dataset, "m")
            elif name.endswith("_m_s"):
                set_units(dataset, "m s-1")


def _placed(sim):
    """Each mesh wall's triangles where they are now: (name, (vertices (3T, 3), triangles (T, 3)))."""
    state = sim.mesh
    for k, name in enumerate(state.names):
        corners = state.tri[state.tri_mesh == k].reshape(-1, 3)
        yield name, (corners, np.arange(len(corners), dtype=np.int64).reshape(-1, 3))
