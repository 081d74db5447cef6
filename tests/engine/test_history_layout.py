"""A contact's history row holds the springs of the modes the scene compiles in, packed:
a frictionless scene stores none, a sliding-only one three columns of nine. A law switch
moves the springs into the new layout, and a checkpoint of the nine-column layout loads
into today's and steps on bitwise the same."""

import pickle

import numpy as np
import pytest

from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law
from engine.kernels import Features, history_columns, load_variant
from engine.simulation import LEGACY_HISTORY_COLUMNS, Simulation

from .test_threads import packed_heap, run, state, two_threads


def with_modes(modes: str) -> ContactLaw:
    """The seed's law with only the friction modes named (S, R, T) switched on."""
    full, off = seed_table1_law(), FrictionSpring()
    return ContactLaw(full.normal_stiffness_n_m, full.normal_damping_n_s_m,
                      full.sliding if "S" in modes else off, full.rolling if "R" in modes else off,
                      full.torsion if "T" in modes else off)


@pytest.mark.parametrize("modes, width", [("", 0), ("S", 3), ("ST", 6), ("SRT", 9)])
def test_the_springs_stored_are_those_of_the_modes_compiled_in(modes, width):
    sim = packed_heap(law=with_modes(modes))
    n, capacity = len(sim.rad), len(sim.nb_j)
    assert sim.hist.shape == sim.scratch_hist.shape == (capacity, width)
    assert sim.whist.shape == (n, len(sim.walls), width)
    sim.step(60)
    assert np.isfinite(sim.pos).all()


def test_a_law_switch_keeps_the_springs_of_the_modes_it_keeps():
    sim = packed_heap(law=with_modes("ST"))
    sim.step(120)
    m = int(sim.nb_start[-1])
    hist, whist = sim.hist[:m].copy(), sim.whist.copy()
    assert np.abs(hist[:, 3:6]).max() > 0 and np.abs(whist[..., 0:3]).max() > 0  # stretched
    sim.set_law(seed_table1_law())  # rolling switched on: between sliding and torsion
    assert sim.hist.shape[1] == sim.scratch_hist.shape[1] == sim.whist.shape[2] == 9
    assert np.array_equal(sim.hist[:m, 0:3], hist[:, 0:3])
    assert np.all(sim.hist[:, 3:6] == 0.0)  # its contacts start unstretched
    assert np.array_equal(sim.hist[:m, 6:9], hist[:, 3:6])
    assert np.array_equal(sim.whist[..., 0:3], whist[..., 0:3])
    assert np.array_equal(sim.whist[..., 6:9], whist[..., 3:6])
    sim.step(30)
    m = int(sim.nb_start[-1])
    stretched = sim.hist[:m].copy()
    sim.set_law(with_modes("S"))  # rolling and torsion dropped
    assert sim.hist.shape[1] == 3
    assert np.array_equal(sim.hist[:m], stretched[:, 0:3])
    sim.step(30)
    assert np.isfinite(sim.pos).all()


@two_threads
def test_a_threaded_scene_switching_on_friction_gains_its_torque_slots_and_keeps_its_bits():
    """A frictionless threaded kernel's slots hold the other side's force only; switched to
    the seed's law they gain torque columns, and 1 and 2 threads still step the same bits."""
    runs = []
    for threads in (1, 2):
        sim = packed_heap(law=with_modes(""), threads=threads, threaded=True)
        assert sim.slot.shape[1] == 3 and sim.hist.shape[1] == 0
        run(sim, (40, 40))
        sim.set_law(seed_table1_law())
        assert sim.slot.shape == (len(sim.nb_j), 6) and sim.hist.shape[1] == 9
        sim.step(80)
        runs.append(state(sim))
    for name, value in runs[0].items():
        assert np.array_equal(value, runs[1][name]), name


def test_a_checkpoint_of_the_nine_column_layout_resumes_the_same():
    """Before the layout followed the modes every row had nine columns: such a checkpoint of
    a sliding-only scene loads with its sliding springs and steps on to the same bits."""
    sim = packed_heap(law=with_modes("S"))
    sim.step(100)
    old = pickle.loads(pickle.dumps(sim.__getstate__()))  # a copy, as a checkpoint file is
    start = LEGACY_HISTORY_COLUMNS["sliding"]
    for name in ("hist", "whist"):
        nine = np.zeros(old[name].shape[:-1] + (9,))
        nine[..., start:start + 3] = old[name]
        old[name] = nine
    resumed = Simulation.__new__(Simulation)
    resumed.__setstate__(old)
    assert resumed.hist.shape == sim.hist.shape and resumed.whist.shape == sim.whist.shape
    run(sim, (50, 150))
    run(resumed, (50, 150))
    for name, value in state(sim).items():
        assert np.array_equal(value, state(resumed)[name]), name


@pytest.mark.parametrize("modes", ["", "S", "R", "T", "SR", "ST", "RT", "SRT"])
def test_the_width_the_admission_counts_is_the_kernels(modes):
    """runout.footprint counts Features.history_width columns; the kernel lays out its own."""
    features = Features("S" in modes, "R" in modes, "T" in modes)
    kernels = load_variant(features)
    assert kernels.HISTORY_WIDTH == features.history_width == 3 * len(modes)
    assert sorted(history_columns(kernels).values()) == list(range(0, 3 * len(modes), 3))
