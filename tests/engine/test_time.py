"""Simulated time (Simulation.time_s) is the last time set plus the steps since times dt:
it does not depend on how the steps were split into calls, it carries on across a change of
dt, and a checkpoint from before (time_s stored as a number) resumes at its time."""

import pickle

import numpy as np

from engine.contact_law import ContactLaw
from engine.simulation import Simulation
from engine.walls import Wall


def heap() -> Simulation:
    rng = np.random.default_rng(5)
    pos = rng.uniform([0.0, 0.0, 0.005], [0.05, 0.05, 0.05], (40, 3))
    return Simulation(pos, np.full(40, 0.004), 2500.0, ContactLaw(2e4, 0.5), [Wall("floor", 2, 0.0, 1.0)],
                      3.3e-5)


def test_time_does_not_depend_on_how_the_steps_are_split():
    whole, split = heap(), heap()
    whole.step(1000)
    for n in (1, 49, 250, 7, 693):
        split.step(n)
    assert whole.time_s == split.time_s == 1000 * 3.3e-5
    assert np.array_equal(whole.pos, split.pos)
    chunked = heap()
    chunked.run(1000, chunk_wall_s=1e-4)  # many short chunks: the same time and state
    assert chunked.time_s == whole.time_s and np.array_equal(chunked.pos, whole.pos)


def test_time_carries_on_across_a_new_dt_and_a_reset():
    sim = heap()
    sim.step(300)
    t = sim.time_s
    sim.set_time_step(1e-5)
    assert sim.time_s == t
    sim.step(200)
    assert sim.time_s == t + 200 * 1e-5
    sim.time_s = 0.0  # the release: time counts from here
    sim.step(10)
    assert sim.time_s == 10 * 1e-5


def test_a_checkpoint_from_before_keeps_its_time():
    sim = heap()
    sim.run(120)  # measures its step rate, which a checkpoint leaves out
    state = sim.__getstate__()
    old = {k: v for k, v in state.items() if k not in ("_time_origin_s", "_origin_steps")}
    old["time_s"] = 0.0123  # how checkpoints stored it before
    restored = Simulation.__new__(Simulation)
    restored.__setstate__(old)
    assert restored.time_s == 0.0123
    restored.step(10)
    assert restored.time_s == 0.0123 + 10 * 3.3e-5
    again = pickle.loads(pickle.dumps(sim))
    assert again.time_s == sim.time_s and "_step_rate" not in sim.__getstate__()
