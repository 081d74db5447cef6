"""The hand-written ParaView writer (runout.writers.vtk) against the `vtk` wheel's XML writers.

Three files, each written by both, zlib level 1 and inline binary on both sides (the
wheel's writers also in their default mode: appended raw data, zlib level 5):
- one coarse-grained field frame (.vti) on the seed's grid (216 x 36 nodes, spacing
  0.01 m on the 2.15 x 0.35 m channel) and on a 4x finer one (861 x 141), a heap whose
  empty nodes have density 0 and NaN velocities, as the coarse graining writes them;
- the channel (.vtp: six quads with their cell data);
- a 10,000-particle frame (.vtp), the earlier comparison.
Times are the best of `--repeat` (default 15) wall and CPU times, the three writers
taking turns, building the VTK objects from the numpy arrays included; sizes are the
files' bytes. VTK's reader loads each file and the arrays are checked equal before
anything is timed. Figures: docs/architecture.md (Result files, ParaView).

    python benchmarks/bench_vtk_writers.py [--repeat 15]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkPoints, vtkStringArray
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkImageData, vtkPolyData
from vtkmodules.vtkIOXML import (vtkXMLImageDataReader, vtkXMLImageDataWriter, vtkXMLPolyDataReader,
                                 vtkXMLPolyDataWriter)

from runout.writers.vtk import FIELD_NAMES, channel_quads, channel_vtp, field_vti, frame_vtp

LENGTH_M, WIDTH_M, HEIGHT_M, GATE_M = 2.15, 0.15, 0.35, 0.15


def field_frame(ny: int, nz: int, rng) -> tuple[np.ndarray, np.ndarray, dict]:
    """A collapsing heap on (nz, ny) nodes: smooth, noisy where occupied, NaN v where empty."""
    y = np.linspace(0.0, LENGTH_M, ny)
    z = np.linspace(0.0, HEIGHT_M, nz)
    yy, zz = np.meshgrid(y, z)
    surface = 0.12 * np.clip(1.0 - yy / 0.6, 0.0, 1.0)
    density = 1200.0 * 0.5 * (1.0 + np.tanh((surface - zz) / 0.008)) * (1 + 0.02 * rng.standard_normal(yy.shape))
    density[(zz > surface + 0.03) | (yy > 0.65)] = 0.0
    empty = density <= 1e-6
    vy = np.where(empty, np.nan, 1.2 * yy / 0.6 * (1 + 0.05 * rng.standard_normal(yy.shape)))
    vz = np.where(empty, np.nan, -0.5 * (1 - yy / 0.6) * (1 + 0.05 * rng.standard_normal(yy.shape)))
    return y, z, {"density_kg_m3": density, "vy_m_s": vy, "vz_m_s": vz}


def _add_arrays(data, arrays: dict) -> None:
    for name, values in arrays.items():
        array = numpy_to_vtk(np.ascontiguousarray(values), deep=False)
        array.SetName(name)
        data.AddArray(array)


def _write(writer, path: Path, dataset, matched: bool) -> None:
    writer.SetFileName(str(path))
    writer.SetHeaderTypeToUInt64()
    writer.SetCompressorTypeToZLib()
    if matched:
        writer.SetDataModeToBinary()
        writer.SetCompressionLevel(1)
    writer.SetInputData(dataset)
    writer.Write()


def wheel_vti(path: Path, y, z, frame: dict, matched: bool) -> None:
    image = vtkImageData()
    image.SetDimensions(1, len(y), len(z))
    image.SetOrigin(WIDTH_M / 2, y[0], z[0])
    dy, dz = y[1] - y[0], z[1] - z[0]
    image.SetSpacing(dy, dy, dz)
    _add_arrays(image.GetPointData(), {name: grid.ravel() for name, grid in frame.items()})
    _add_arrays(image.GetFieldData(), {"TimeValue": [0.3], "peak_min_density_kg_m3": [120.0]})
    _write(vtkXMLImageDataWriter(), path, image, matched)


def _polydata(points: np.ndarray) -> vtkPolyData:
    polydata = vtkPolyData()
    vtk_points = vtkPoints()
    vtk_points.SetData(numpy_to_vtk(points, deep=False))
    polydata.SetPoints(vtk_points)
    return polydata


def _cells(offsets: np.ndarray, connectivity: np.ndarray) -> vtkCellArray:
    cells = vtkCellArray()
    cells.SetData(numpy_to_vtk(offsets, deep=False), numpy_to_vtk(connectivity, deep=False))
    return cells


def wheel_channel(path: Path, matched: bool) -> None:
    walls, corners = channel_quads(LENGTH_M, WIDTH_M, HEIGHT_M, GATE_M)
    n = len(walls)
    polydata = _polydata(corners)
    polydata.SetPolys(_cells(4 * np.arange(n + 1, dtype=np.int64), np.arange(4 * n, dtype=np.int64)))
    names = vtkStringArray()
    names.SetName("wall")
    for wall in walls:
        names.InsertNextValue(wall.name)
    polydata.GetCellData().AddArray(names)
    gate = np.array([w.name == "gate" for w in walls], dtype=np.uint8)
    _add_arrays(polydata.GetCellData(), {"wall_id": np.arange(n, dtype=np.int64), "gate": gate,
                                         "removed_at_s": np.where(gate == 1, 0.0, np.nan)})
    _write(vtkXMLPolyDataWriter(), path, polydata, matched)


def wheel_particles(path: Path, pos, vel, omg, rad, matched: bool) -> None:
    n = len(rad)
    ids = np.arange(n, dtype=np.int64)
    polydata = _polydata(pos)
    polydata.SetVerts(_cells(np.arange(n + 1, dtype=np.int64), ids))
    _add_arrays(polydata.GetPointData(),
                {"id": ids, "radius": rad, "velocity": vel, "angular_velocity": omg})
    _write(vtkXMLPolyDataWriter(), path, polydata, matched)


def best_s(writers: list, repeat: int) -> list[tuple[float, float]]:
    """The best (wall, CPU) time of each writer, taking turns, so that a change of load
    hits all alike; the CPU time (this process's) is what a busy machine disturbs least."""
    best = [(float("inf"), float("inf"))] * len(writers)
    for _ in range(repeat):
        for i, write in enumerate(writers):
            w0, c0 = time.perf_counter(), time.process_time()
            write()
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            best[i] = (min(best[i][0], wall), min(best[i][1], cpu))
    return best


def read(reader_class, path: Path):
    reader = reader_class()
    reader.SetFileName(str(path))
    reader.Update()
    assert reader.GetErrorCode() == 0, path
    return reader.GetOutput()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        cases = []
        for ny, nz in ((216, 36), (861, 141)):
            y, z, frame = field_frame(ny, nz, rng)

            def check(path, frame=frame, shape=(nz, ny)):
                image = read(vtkXMLImageDataReader, path)
                for name in FIELD_NAMES:
                    got = vtk_to_numpy(image.GetPointData().GetArray(name)).reshape(shape)
                    np.testing.assert_array_equal(got, frame[name])

            cases.append((f"field frame .vti {ny}x{nz}", "vti",
                          lambda y=y, z=z, f=frame: field_vti(
                              y, z, WIDTH_M / 2, f, {"TimeValue": 0.3, "peak_min_density_kg_m3": 120.0}),
                          lambda path, matched, y=y, z=z, f=frame: wheel_vti(path, y, z, f, matched),
                          check))
        cases.append(("channel .vtp (6 quads)", "vtp",
                      lambda: channel_vtp(LENGTH_M, WIDTH_M, HEIGHT_M, GATE_M),
                      wheel_channel,
                      lambda path: read(vtkXMLPolyDataReader, path).GetNumberOfPolys() == 6 or 1 / 0))
        n = 10_000
        pos, vel, omg = (rng.uniform(0.0, 0.3, (n, 3)), rng.normal(0, 0.3, (n, 3)), rng.normal(0, 10, (n, 3)))
        rad = rng.uniform(5e-3, 1.5e-2, n)

        def check_particles(path):
            np.testing.assert_array_equal(
                vtk_to_numpy(read(vtkXMLPolyDataReader, path).GetPoints().GetData()), pos)

        cases.append(("particle frame .vtp 10,000", "vtp", lambda: frame_vtp(pos, vel, omg, rad),
                      lambda path, matched: wheel_particles(path, pos, vel, omg, rad, matched),
                      check_particles))
        for label, ext, ours, wheel, check in cases:
            mine, matched, default = (out / f"{k}.{ext}" for k in ("ours", "matched", "default"))
            mine.write_bytes(ours())
            wheel(matched, True)
            wheel(default, False)
            for path in (mine, matched, default):
                check(path)
            times = best_s([lambda: mine.write_bytes(ours()), lambda: wheel(matched, True),
                            lambda: wheel(default, False)], args.repeat)
            sizes = [path.stat().st_size for path in (mine, matched, default)]
            rows.append((label, *(x for pair in zip(sizes, times) for x in pair)))
    print(f"best of {args.repeat}: bytes, wall ms / CPU ms")
    print(f"{'file':28} {'hand-written':>26} {'vtk, binary zlib 1':>26} {'vtk, default':>26}")
    for label, *figures in rows:
        cells = [f"{figures[i]:>10,d} {1e3 * figures[i + 1][0]:6.2f} / {1e3 * figures[i + 1][1]:6.2f}"
                 for i in (0, 2, 4)]
        print(f"{label:28} " + " ".join(f"{c:>26}" for c in cells))


if __name__ == "__main__":
    main()
