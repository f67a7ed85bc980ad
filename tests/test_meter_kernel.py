"""The compiled meters (`portsim.terminal.meter_kernel`) give the bits of their numpy references
on generated fleets: speed traces with stops and crawls, loads and duty changing, bays entered and
left, steps of uneven length."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from portsim.terminal.energy import SINGLE_AGV_ENERGY, SMALL_AGV_ENERGY, EnergyMeter, EnergySpec
from portsim.terminal.spots import StandstillMeter


def _traces(seed: int, n: int, steps: int):
    """Speeds (steps, n) [m/s]: drives at 0-8 m/s, exact stops and crawls below the thresholds,
    the odd reversal; bays (steps, n); loads and duties changing every few steps; step lengths."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(-1.0, 8.0, (steps, n))
    stop = rng.random((steps, n)) < 0.35
    v[stop] = 0.0
    crawl = rng.random((steps, n)) < 0.1
    v[crawl] = rng.uniform(-0.05, 0.05, crawl.sum())
    v[:, 0] = np.repeat(rng.random(steps // 10 + 1) < 0.5, 10)[:steps] * 3.0  # long spells
    bays = np.repeat(rng.random((steps // 5 + 1, n)) < 0.3, 5, axis=0)[:steps]
    payload = np.where(rng.random((steps, n)) < 0.5, 0.0, rng.choice([14000.0, 22000.0, 24000.0], (steps, n)))
    duty = rng.random((steps, n)) < 0.8
    dt = np.where(rng.random(steps) < 0.9, 0.1, rng.uniform(0.01, 0.5, steps))
    return v, bays, payload, duty, dt


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 48), steps=st.integers(1, 300),
       spec=st.sampled_from([SMALL_AGV_ENERGY, SINGLE_AGV_ENERGY, EnergySpec(5000.0, 0.02, 1.0, 0.0, 0.0)]))
def test_energy_kernel_is_the_numpy_reference_bit_for_bit(seed, n, steps, spec):
    v, _bays, payload, duty, dt = _traces(seed, n, steps)
    compiled, reference = EnergyMeter(spec, n), EnergyMeter(spec, n, compiled=False)
    for k in range(steps):
        if k % 7 == 0:  # the director sets the load only when the ops change it
            for m in (compiled, reference):
                m.set_load(payload[k], duty[k])
        compiled.advance(v[k], float(dt[k]))
        reference.advance(v[k], float(dt[k]))
    for name in ("energy_j", "distance_empty_m", "distance_loaded_m"):
        assert getattr(compiled, name).tobytes() == getattr(reference, name).tobytes(), name
    assert compiled.totals() == reference.totals()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 48), steps=st.integers(1, 300),
       threshold=st.sampled_from([0.1, 0.01, 1.0]))
def test_standstill_kernel_is_the_numpy_reference_bit_for_bit(seed, n, steps, threshold):
    v, bays, _payload, _duty, dt = _traces(seed, n, steps)
    compiled, reference = StandstillMeter(n, threshold), StandstillMeter(n, threshold, compiled=False)
    t_s = 0.0
    for k in range(steps):
        t_s += float(dt[k])
        compiled.step(t_s, v[k], bays[k].tolist())  # a list, as the director passes it
        reference.step(t_s, v[k], bays[k])
    for name in ("since_s", "max_s", "max_start_s"):
        assert getattr(compiled, name).tobytes() == getattr(reference, name).tobytes(), name
    assert compiled.totals() == reference.totals()


def test_standstill_kernel_spell_by_hand():
    """One vehicle at rest from 0.1 s to 0.4 s (its spell starts at the step before the first
    still sample), moves, then rests 0.2 s; the longest spell is 0.3 s from 0.1 s."""
    meter = StandstillMeter(1)
    for t_s, v in [(0.1, 2.0), (0.2, 0.0), (0.3, 0.0), (0.4, 0.0), (0.5, 1.0), (0.6, 0.0), (0.7, 0.0)]:
        meter.step(t_s, [v], [False])
    assert meter.max_s[0] == 0.4 - 0.1 and meter.max_start_s[0] == 0.1
    assert meter.since_s[0] == 0.5  # the second spell, still open
