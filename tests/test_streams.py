"""The registry of random streams: keys unique per seed domain, draws fixed by (seed, stream, index)."""
import numpy as np

from portsim.util import streams


def test_no_two_streams_of_one_domain_share_a_key():
    seen = {}
    for s in streams.STREAMS:
        assert (s.domain, s.key) not in seen, f"{s.name} and {seen[(s.domain, s.key)]} share a key"
        seen[(s.domain, s.key)] = s.name
    assert len({s.name for s in streams.STREAMS}) == len(streams.STREAMS)


def test_a_stream_is_the_seed_sequence_of_its_key():
    a = streams.rng(7, streams.FAULTS, 2, 1).random(3)
    b = np.random.default_rng([7, 11, 2, 1]).random(3)
    np.testing.assert_array_equal(a, b)
    # the root stream of a seed is numpy's default_rng(seed): the job list keeps its draws
    np.testing.assert_array_equal(streams.rng(5, streams.JOBS).random(4), np.random.default_rng(5).random(4))
    assert not np.array_equal(streams.rng(5, streams.FLEET_NOISE).random(4), streams.rng(5, streams.FAULTS).random(4))
