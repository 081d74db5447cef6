"""Load time and peak RSS of a pickled settled column (or checkpoint) in a fresh process: as
`pickle.loads(read_bytes())` did ("loads") or streamed ("stream", runout.pickle_files); with
a third argument, re-pickled there by the current code (docs/benchmarks.md, "Memory").

    python benchmarks/bench_pickle_load.py loads ENTRY.pickle
    python benchmarks/bench_pickle_load.py stream ENTRY.pickle /tmp/slim.pickle
"""
import sys, resource, time, pickle, os
mode, path = sys.argv[1], sys.argv[2]
import engine, numpy as np  # noqa
from runout.pickle_files import read_pickle, write_pickle
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
if mode == "loads":
    col = pickle.loads(open(path, "rb").read())
else:
    col = read_pickle(path)
load_s = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(f"{mode}: load {load_s:.1f} s, peak RSS {peak/1024:.0f} MB (before load {base/1024:.0f} MB)", flush=True)
if len(sys.argv) > 3:
    t = time.perf_counter()
    write_pickle(sys.argv[3], col)
    print(f"  wrote {sys.argv[3]}: {os.path.getsize(sys.argv[3])/1e6:.0f} MB in {time.perf_counter()-t:.1f} s, peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024:.0f} MB")
