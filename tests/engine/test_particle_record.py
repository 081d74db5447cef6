"""A particle's position, velocity, angular velocity and radius live in one record
(Simulation.particles), and stay so through a checkpoint and a refresh of the forces."""

import pickle

import numpy as np

from engine.simulation import PARTICLE_RECORD

from .test_threads import packed_heap, run, state


def packed(sim, *arrays) -> bool:
    return all(a.base is sim.particles for a in arrays) and sim.particles.shape == (len(sim.rad), PARTICLE_RECORD)


def test_the_state_is_one_record_a_particle_through_steps_refreshes_and_checkpoints():
    sim = packed_heap()
    assert packed(sim, sim.pos, sim.vel, sim.omg, sim.rad)
    sim.step(30)
    sim.set_law(sim.law)  # a refresh of the forces at the half-step velocities
    assert packed(sim, sim.pos, sim.vel, sim.omg, sim.rad)
    half_vel, half_omg = sim._half_step_velocity
    assert half_vel.strides == sim.vel.strides and half_omg.strides == sim.omg.strides
    loaded = pickle.loads(pickle.dumps(sim))
    assert "particles" not in sim.__getstate__()  # the arrays pickle on their own, as before
    assert packed(loaded, loaded.pos, loaded.vel, loaded.omg, loaded.rad)
    assert loaded._half_step_velocity[0].strides == loaded.vel.strides
    for a, b in zip(sim._half_step_velocity, loaded._half_step_velocity):
        assert np.array_equal(a, b)


def test_a_checkpoint_of_four_arrays_resumes_in_the_record_bitwise_the_same():
    """A checkpoint written before the record (pos, vel, omg and rad contiguous arrays of
    their own, no `particles`) loads into the record and steps on to the same bits."""
    sim = packed_heap()
    sim.step(50)
    old = sim.__getstate__()
    for name in ("pos", "vel", "omg", "rad"):
        old[name] = np.ascontiguousarray(old[name])
    loaded = pickle.loads(pickle.dumps(sim))
    loaded.__setstate__(pickle.loads(pickle.dumps(old)))
    assert packed(loaded, loaded.pos, loaded.vel, loaded.omg, loaded.rad)
    run(sim, (150, 100, 100))
    run(loaded, (150, 100, 100))
    for name, value in state(sim).items():
        assert np.array_equal(value, state(loaded)[name]), name
