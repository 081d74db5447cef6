"""What a designer reads from a run, as pure functions of particle snapshots.

Run-out, lateral profiles, coarse-grained fields and the peak table never touch the
simulation: they take arrays, so they are tested on hand-built particle sets.
"""
