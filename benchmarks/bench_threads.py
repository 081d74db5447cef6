"""Thread scaling of one run: the serial kernel against the threaded one at 1 and 2 threads.

    python benchmarks/bench_threads.py                      # N = 1e4 and 1e5
    python benchmarks/bench_threads.py --sizes 10000 100000 1000000
    python benchmarks/bench_threads.py --quick              # smoke mode (N = 2000)
    python benchmarks/bench_threads.py --schemes            # also: which parallel scheme wins

Scene: the settled box of benchmarks/_scenes.py (seed law, dt = t_c/50, floor and four
walls), stepped from rest. Every configuration steps the same packing from the same
state, measured in the same process minutes apart; rates are particle-steps per WALL
second (two threads spend two CPU-seconds a second), best of `--repeats`. Parallel
efficiency = rate(2 threads) / (2 x rate(serial kernel)). The threaded kernel's
trajectory is checked bitwise the same at 1 and 2 threads after the timed steps.

--schemes times one force evaluation (pairs and walls, no kick, no rebuild) of:
  serial      the serial kernel (half list, both sides added as they come)
  blocks      the threaded kernel (what the engine runs): half list in fixed blocks of
              BLOCK particles; a block adds both sides of its own pairs as the serial loop
              does, the other side of a pair reaching a later block goes into the pair's
              slot, and each particle then gathers its slots in list order
  gather-all  half list, the other side of EVERY pair into its slot, then the gather (the
              scheme of the first threaded kernel: more slot traffic)
  buffers     half list split into a fixed number of chunks (8), each adding both sides
              into its own force/torque buffer with the serial pair loop, buffers summed
              in a fixed order
  full        full list (each pair in both particles' lists, history per direction), each
              particle sums its own side only: every pair is computed twice. Timed with
              the gather-all pair loop over the full list without the gather, which also
              writes the unused slot: a slight overestimate of a dedicated full-list loop.
gather-all and full run a copy of the threaded kernel with every pair sent to its slot
(two lines of template.py replaced, see all_slots_variant).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

import _scenes as S
from engine.kernels import Features, variant_source
from runout.cores import available_cores


def steps_for(n: int, quick: bool) -> int:
    return max(10, int((3e5 if quick else 3e6) / n))


def busy_seconds() -> float:
    """CPU seconds the whole machine has been busy (all cores, /proc/stat)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


OTHERS = []  # cores' worth of other processes' CPU during each best timing


def timed(fn, repeats: int) -> float:
    """Best wall time of `repeats` calls; notes in OTHERS how many cores' worth of CPU the
    other processes of the machine used during that best call (the machine is shared)."""
    best, others = float("inf"), float("nan")
    for _ in range(repeats):
        b0, c0, t0 = busy_seconds(), time.process_time(), time.perf_counter()
        fn()
        wall = time.perf_counter() - t0
        if wall < best:
            best = wall
            others = max(0.0, (busy_seconds() - b0) - (time.process_time() - c0)) / wall
    OTHERS.append(others)
    return best


def scaling_row(packing: S.Packing, steps: int, repeats: int, threads: int) -> dict:
    """Rates of the serial kernel and of the threaded kernel at 1..threads threads."""
    law = S.law_variant("full")
    n = packing.n
    row = {"n": n, "steps": steps}
    sims = {"serial": S.box_simulation(packing, law),
            **{f"threaded_{t}": S.box_simulation(packing, law, threads=t, threaded=True)
               for t in range(1, threads + 1)}}
    for sim in sims.values():
        sim.step(2)  # compile / load outside the timing
    for name, sim in sims.items():
        seconds = timed(lambda: sim.step(steps), repeats)
        row[name] = S.rate(n, steps, seconds)
        row[f"{name}_wall_s"] = seconds
        row[f"{name}_others"] = OTHERS[-1]
    row["rebuilds"] = sims["serial"].rebuilds
    a, b = sims["threaded_1"], sims[f"threaded_{threads}"]
    row["bitwise_1_vs_max"] = all(np.array_equal(getattr(a, k), getattr(b, k))
                                  for k in ("pos", "vel", "omg", "frc", "trq", "hist", "whist"))
    row["speedup"] = row[f"threaded_{threads}"] / row["serial"]
    row["efficiency"] = row["speedup"] / threads
    return row


# --- the schemes ----------------------------------------------------------------------


@njit(parallel=True)
def buffers_forces(kernel_pairs, kernel_walls, chunks, pos, vel, omg, rad, mass, fbuf, tbuf,
                   nb_start, nb_j, hist, pflag, slot, w_axis, w_pos, w_sign, whist, wflag, law,
                   wlaw, gravity, dt, frc, trq):
    n = pos.shape[0]
    per = (n + chunks - 1) // chunks
    for c in prange(chunks):
        fb = fbuf[c]
        tb = tbuf[c]
        for i in range(n):
            for a in range(3):
                fb[i, a] = 0.0
                tb[i, a] = 0.0
        i0 = c * per
        i1 = min(n, i0 + per)
        for i in range(i0, i1):
            for a in range(3):
                fb[i, a] = mass[i] * gravity[a]
        kernel_pairs(i0, i1, pos, vel, omg, rad, mass, fb, tb, nb_start, nb_j, hist, pflag, slot,
                     law, gravity, dt, 0.0)
        kernel_walls(i0, i1, pos, vel, omg, rad, fb, tb, w_axis, w_pos, w_sign, whist, wflag,
                     wlaw, dt, 0.0)
    for i in prange(n):
        for a in range(3):
            f = 0.0
            t = 0.0
            for c in range(chunks):
                f += fbuf[c, i, a]
                t += tbuf[c, i, a]
            frc[i, a] = f
            trq[i, a] = t


@njit(parallel=True)
def full_forces(kernel_pairs, kernel_walls, block, pos, vel, omg, rad, mass, frc, trq, nb_start,
                nb_j, hist, pflag, slot, w_axis, w_pos, w_sign, whist, wflag, law, wlaw, gravity,
                dt):
    n = pos.shape[0]
    n_blocks = (n + block - 1) // block
    for b in prange(n_blocks):
        i0 = b * block
        i1 = min(n, i0 + block)
        for i in range(i0, i1):
            for a in range(3):
                frc[i, a] = mass[i] * gravity[a]
                trq[i, a] = 0.0
        kernel_pairs(i0, i1, pos, vel, omg, rad, mass, frc, trq, nb_start, nb_j, hist, pflag, slot,
                     law, gravity, dt, 0.0)
        kernel_walls(i0, i1, pos, vel, omg, rad, frc, trq, w_axis, w_pos, w_sign, whist, wflag,
                     wlaw, dt, 0.0)


def all_slots_variant():
    """The threaded kernel with the other side of every pair sent to its slot (and every
    pair in the gather's index): the gather-all scheme, and the full-list proxy."""
    source = variant_source(Features(True, True, True, threaded=True))
    for old, new in (("if THREADED and j >= i1:", "if THREADED:"),
                     ("end = (i // BLOCK + 1) * BLOCK", "end = 0")):
        assert source.count(old) >= 1, old
        source = source.replace(old, new)
    folder = Path(tempfile.mkdtemp(prefix="runout-bench-kernel-"))
    path = folder / "runout_kernel_all_slots.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def full_list(sim):
    """Both directions of every pair of sim's half list, CSR sorted by j per i."""
    n = len(sim.rad)
    m = int(sim.nb_start[-1])
    i = np.repeat(np.arange(n), np.diff(sim.nb_start))
    j = sim.nb_j[:m]
    src = np.concatenate([i, j])
    dst = np.concatenate([j, i])
    order = np.lexsort((dst, src))
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=start[1:])
    return start, np.ascontiguousarray(dst[order]), order


def scheme_rows(packing: S.Packing, evaluations: int, repeats: int, threads: int) -> list[dict]:
    law = S.law_variant("full")
    n = packing.n
    serial = S.box_simulation(packing, law)
    threaded = S.box_simulation(packing, law, threads=threads, threaded=True)
    for sim in (serial, threaded):
        sim.step(20)  # some touching contacts with stretched springs
    ks, kt = serial.k, threaded.k

    def forces(sim, k):
        return lambda: [k.compute_forces(sim.pos, sim.vel, sim.omg, sim.rad, sim.mass, sim.frc,
                                         sim.trq, sim.nb_start, sim.nb_j, sim.hist, sim.pflag,
                                         sim.inc_start, sim.inc_p, sim.slot, sim.w_axis, sim.w_pos,
                                         sim.w_sign, sim.whist, sim.wflag, sim._law, sim._wlaw,
                                         sim.gravity, sim.dt_s, sim.stats)
                        for _ in range(evaluations)]

    chunks = 8
    fbuf = np.zeros((chunks, n, 3))
    tbuf = np.zeros((chunks, n, 3))
    s = serial

    def buffers():
        for _ in range(evaluations):
            buffers_forces(ks.pair_forces, ks.wall_forces, chunks, s.pos, s.vel, s.omg, s.rad,
                           s.mass, fbuf, tbuf, s.nb_start, s.nb_j, s.hist, s.pflag, s.slot,
                           s.w_axis, s.w_pos, s.w_sign, s.whist, s.wflag, s._law, s._wlaw,
                           s.gravity, s.dt_s, s.frc, s.trq)

    ka = all_slots_variant()
    gather_all = S.box_simulation(packing, law, threads=threads, threaded=True)
    gather_all.k = ka
    gather_all._alloc_incoming(len(gather_all.nb_j))
    ka.build_incoming(gather_all.nb_start, gather_all.nb_j, gather_all.inc_start, gather_all.inc_p)
    gather_all.step(20)

    f_start, f_j, order = full_list(threaded)
    m = int(threaded.nb_start[-1])
    f_hist = np.ascontiguousarray(np.concatenate([threaded.hist[:m], threaded.hist[:m]])[order])
    f_flag = np.ascontiguousarray(np.concatenate([threaded.pflag[:m], threaded.pflag[:m]])[order])
    f_slot = np.zeros((len(f_j), 6))
    t = threaded

    def full():
        for _ in range(evaluations):
            full_forces(ka.pair_forces, ka.wall_forces, ka.BLOCK, t.pos, t.vel, t.omg, t.rad,
                        t.mass, t.frc, t.trq, f_start, f_j, f_hist, f_flag, f_slot, t.w_axis,
                        t.w_pos, t.w_sign, t.whist, t.wflag, t._law, t._wlaw, t.gravity, t.dt_s)

    rows = []
    for name, fn, uses_threads in (("serial", forces(serial, ks), False),
                                   ("blocks", forces(threaded, kt), True),
                                   ("gather-all", forces(gather_all, ka), True),
                                   ("buffers", buffers, True), ("full", full, True)):
        for nt in (range(1, threads + 1) if uses_threads else [1]):
            numba.set_num_threads(nt)
            fn()  # compile, warm
            seconds = timed(fn, repeats)
            rows.append({"n": n, "scheme": name, "threads": nt,
                         "rate": S.rate(n, evaluations, seconds), "others": OTHERS[-1]})
    base = rows[0]["rate"]
    for r in rows:
        r["ratio_to_serial"] = r["rate"] / base
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--schemes", action="store_true", help="also time the parallel schemes")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    threads = min(available_cores(), numba.config.NUMBA_NUM_THREADS)
    sizes = [2000] if args.quick else args.sizes
    print(f"load average before: {S.load_average()}; {threads} threads at most, "
          f"threading layer {os.environ.get('NUMBA_THREADING_LAYER', 'default')}")
    out = {"scaling": [], "schemes": []}
    for n in sizes:
        packing = S.settled_box(n, threads=threads)
        if n >= 10**6:
            args.schemes = False  # the schemes' extra lists would not fit beside it
        steps = steps_for(n, args.quick)
        row = scaling_row(packing, steps, args.repeats, threads)
        out["scaling"].append(row)
        rates = ", ".join(f"{k} {row[k]:.3g} (others {row[k + '_others']:.2f} cores)" for k in row
                          if k == "serial" or k.startswith("threaded_") and k.count("_") == 1)
        print(f"  N={n}: {steps} steps, particle-steps/s: {rates}; {threads} threads / serial "
              f"{row['speedup']:.2f}, efficiency {row['efficiency']:.2f}, "
              f"bitwise 1 vs {threads} threads: {row['bitwise_1_vs_max']}", flush=True)
        if args.schemes:
            rows = scheme_rows(packing, max(5, steps // 2), args.repeats, threads)
            out["schemes"] += rows
            for r in rows:
                print(f"    scheme {r['scheme']:8s} {r['threads']} thread(s): {r['rate']:.3g} "
                      f"particle-evaluations/s, {r['ratio_to_serial']:.2f} x serial "
                      f"(others {r['others']:.2f} cores)", flush=True)
    print(f"numba {numba.__version__}, threading layer {numba.threading_layer()}; "
          f"load average after: {S.load_average()}")
    hdr = ["N", "steps", "serial", *[f"threaded, {t} thr" for t in range(1, threads + 1)],
           f"{threads} thr / serial", "efficiency", f"{threads} thr / 1 thr threaded", "bitwise",
           "others' load [cores]"]
    print("| " + " | ".join(hdr) + " |\n|" + "---|" * len(hdr))
    for r in out["scaling"]:
        cells = [r["n"], r["steps"], f"{r['serial']:.3g}",
                 *[f"{r[f'threaded_{t}']:.3g}" for t in range(1, threads + 1)],
                 f"{r['speedup']:.2f}", f"{r['efficiency']:.2f}",
                 f"{r[f'threaded_{threads}'] / r['threaded_1']:.2f}", r["bitwise_1_vs_max"],
                 " / ".join(f"{r[k]:.2f}" for k in r if k.endswith("_others"))]
        print("| " + " | ".join(str(c) for c in cells) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
