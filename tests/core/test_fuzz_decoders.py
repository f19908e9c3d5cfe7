"""Fixed-seed fuzzing of the serial protocol decoders (WitMotion, GAIP line, HiPNUC).

A decoder sees whatever a port delivers: cut anywhere, bytes lost, line noise, another device's
protocol. It must never raise, every sample it emits has a finite unit quaternion and finite
acceleration, and its counters agree with what it emitted. Inputs: mutated valid streams, fed in
chunks of varying size (fuzz_targets._feed_in_chunks), and raw random bytes.
"""
from hypothesis import given
from hypothesis import strategies as st

from fuzz_support import OPS, assert_contract, check_mutated, fuzz_settings
from gaip_mocap.devtools.fuzz_targets import seeds
from gaip_mocap.gaip_blender.devices.gaip_line import GaipLineDecoder
from gaip_mocap.gaip_blender.devices.hipnuc import HipnucDecoder
from gaip_mocap.gaip_blender.devices.witmotion import WitMotionDecoder


@fuzz_settings(150)
@given(st.integers(0, 9), OPS)
def test_witmotion_mutations(seed, ops):
    check_mutated("witmotion", seed, ops)


@fuzz_settings(200)
@given(st.integers(0, 9), OPS)
def test_gaip_line_mutations(seed, ops):
    check_mutated("gaip_line", seed, ops)


@fuzz_settings(150)
@given(st.integers(0, 9), OPS, st.booleans())
def test_hipnuc_mutations(seed, ops, fix):
    """fix: CRCs recomputed after mutating, so the record parser sees the damage (else the CRC does)."""
    check_mutated("hipnuc", seed, ops, fix)


@fuzz_settings(100)
@given(st.binary(max_size=400), st.sampled_from(["witmotion", "gaip_line", "hipnuc"]))
def test_random_bytes(data, name):
    assert_contract(name, data)


@fuzz_settings(60)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=30))
def test_any_chunking_gives_the_same_samples(cuts):
    """Where the port happens to cut the stream does not change what is decoded."""
    for cls, name in ((WitMotionDecoder, "witmotion"), (GaipLineDecoder, "gaip_line"), (HipnucDecoder, "hipnuc")):
        data = seeds(name)[0] * 2
        whole = cls().feed(data, 1.0)
        dec, got, i, k = cls(), [], 0, 0
        while i < len(data):
            n = cuts[k % len(cuts)]
            got += dec.feed(data[i:i + n], 1.0)
            i, k = i + n, k + 1
        assert [s.sensor for s in got] == [s.sensor for s in whole]
        assert all((a.quat == b.quat).all() and (a.acc == b.acc).all() for a, b in zip(got, whole))
        assert len(whole) > 0
