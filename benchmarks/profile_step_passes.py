"""The kernel functions of one step timed one by one in the seed's flowing channel (N = 500,
paper-mono-a1.1 released and stepped 0.25 s): the whole step, wall_forces, pair_forces,
init_forces, minimum of 5 rounds (docs/benchmarks.md, "Why the kernel is as it is: the wall list").

    python benchmarks/profile_step_passes.py
"""
import time, os
os.environ["RUNOUT_SETTLED_CACHE_DIR"] = "/tmp/sc_exp"
from api_schemas import get_preset
from runout.pipeline import prepared_column
from runout.plan import plan
req = get_preset("paper-mono-a1.1"); p = plan(req)
col = prepared_column(req, p, 1)
sim = col.sim
sim.remove_wall("gate") if any(w.name == "gate" for w in sim.walls) else None
sim.step(int(0.25 / sim.dt_s))  # flowing state
k = sim.k
n = len(sim.rad)
def t(label, fn, reps=3000):
    fn()
    best = 1e9
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps): fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    print(f"{label:14s} {best*1e6:7.2f} us")
    return best
whist = sim.whist.copy(); wflag = sim.wflag.copy(); hist = sim.hist.copy(); pflag = sim.pflag.copy()
frc = sim.frc.copy(); trq = sim.trq.copy()
step = t("whole step", lambda: sim.step(1), 2000)
w = t("wall_forces", lambda: k.wall_forces(0, n, sim.pos, sim.vel, sim.omg, sim.rad, sim.mass, frc, trq, sim.w_axis, sim.w_pos, sim.w_sign, whist, wflag, sim.wl_start, sim.wl_w, sim._wlaw, sim.dt_s, 0.0))
pf = t("pair_forces", lambda: k.pair_forces(0, sim.nb_start[n], n, sim.pos, sim.vel, sim.omg, sim.rad, sim.mass, sim.nb_j, sim.pair_i, hist, pflag, frc, trq, sim._law, sim.dt_s, 0.0))
i = t("init_forces", lambda: k.init_forces(0, n, sim.mass, sim.gravity, frc, trq))
print("listed pairs/particle", sim.nb_start[n] / n, "touching", pflag[:sim.nb_start[n]].mean() * sim.nb_start[n] / n, "wall contacts/particle", wflag.sum() / n)
