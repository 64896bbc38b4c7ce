"""A run's record may reuse the memory of an earlier record (smartgym.engine.record_memory): only memory nothing
refers to any more, and nothing of what was there shows through.

The reference values are the runs themselves on fresh memory: the engine is deterministic, so a run on reused
memory must give the same record bit for bit. The reused memory is first filled with NaN, so that a row the loop
did not write would fail the run (a NaN in a record is a divergence) or differ.
"""

from __future__ import annotations

import numpy as np
import pytest

import smartgym
from smartgym.build import build
from smartgym.engine import record_memory
from smartgym.simulate import run_plan

CASES = {
    "continuous": ("crank-part1", "simulation.duration=2"),
    # every 10th sample kept: the record is filled from a buffer, chunk by chunk
    "decimated": ("crank-part1", "simulation.duration=2", "simulation.output_rate=100"),
    "sampled": ("crank-safety", "simulation.duration=2"),
}


def _trajectory(name, *overrides):
    return run_plan(build(smartgym.load_scenario(smartgym.builtin_path(name), list(overrides))))


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_record_on_reused_memory_is_the_record_on_fresh_memory(case):
    record_memory.release()
    fresh = _trajectory(*CASES[case]).data.copy()  # the spare now holds this run's memory, referred to by nothing
    record_memory._spare.fill(np.nan)
    address = record_memory._spare.ctypes.data  # not a reference: the test must not hold the buffer itself
    again = _trajectory(*CASES[case])
    assert again.data.ctypes.data == address, "the spare buffer was not reused"
    assert again.data.flags.f_contiguous
    np.testing.assert_array_equal(again.data, fresh)


def test_a_record_still_referred_to_is_never_written_over():
    """A trajectory kept, and a DataFrame that wraps its columns without copying (Trajectory.frame's way): the next
    run gets other memory, and the kept record is unchanged."""
    import pandas as pd

    record_memory.release()
    kept = _trajectory(*CASES["continuous"])
    frame = pd.DataFrame(kept.data, columns=list(kept.columns), copy=False)
    before = kept.data.copy()
    other = _trajectory("crank-part1", "simulation.duration=2", "machine.xdot0=1.5")
    assert not np.shares_memory(other.data, kept.data)
    np.testing.assert_array_equal(kept.data, before)
    del kept
    # the DataFrame alone still refers to the memory: a run that wrote there would change it (another start)
    third = _trajectory("crank-part1", "simulation.duration=2", "machine.xdot0=2.0")
    assert not np.array_equal(third.data, before)
    np.testing.assert_array_equal(frame.to_numpy(), before)


def test_a_long_runs_memory_is_not_kept_for_the_short_runs_after_it():
    """A 20 s run, then a 2 s one (a tenth of its rows): the short run gets its own memory, and the spare is then
    the short run's size, so a long-lived process keeps about one record of its last run, not of its largest."""
    record_memory.release()
    long = _trajectory("crank-part1", "simulation.duration=20")
    long_size = long.data.size
    del long
    short = _trajectory(*CASES["continuous"])
    assert record_memory._spare.size == short.data.size < long_size / 5
