"""What runs between the step loop's chunks, timed one by one on the seed's settled column
(N = 500, paper-mono-a1.1): a guard call (engine.guards.RunGuards), check_finite, the
kinetic and stored elastic energy; and, inside the loop, a list rebuild and the fused
kick-kick-drift
(docs/benchmarks.md, "Why the product path is as it is: guards in compiled passes").
Minimum of 5 rounds, microseconds a call.

    python benchmarks/profile_between_chunks.py
"""
import time

from api_schemas import get_preset
from engine.guards import make_guards
from runout.pipeline import prepared_column, request_channel
from runout.plan import plan

req = get_preset("paper-mono-a1.1")
col = prepared_column(req, plan(req), req.run.seed)
sim = col.sim
guard = make_guards(request_channel(req), sim=sim)


def timed(label, fn, reps=2000):
    fn()
    best = 1e9
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    print(f"{label:18s} {best * 1e6:8.1f} us")


timed("guard call", lambda: guard(sim))
timed("check_finite", sim.check_finite)
timed("kinetic energy", sim.kinetic_energy_j)
timed("elastic energy", sim.elastic_energy_j)
timed("step", lambda: sim.step(1), 500)
timed("rebuild", sim._rebuild, 300)
k = sim.k
vel, omg = sim.vel.copy(), sim.omg.copy()
pos = sim.pos.copy()
timed("kick_kick_drift", lambda: k.kick_kick_drift(pos, vel, omg, sim.frc, sim.trq, sim.inv_mass,
                                                   sim.inv_inertia, 0.0, sim.mass, sim.gravity,
                                                   sim.pos_ref, 0.0))
