"""Fixed-seed fuzzing of the mocap readers and maps: BVH (reader, and the whole retarget path), ASF,
AMC, cmu-expmap (motion and skeleton.json), skeleton-map JSON, and the model card.

Seed files (short cuts of the fixtures in tests/fixtures/mocap, the built-in maps) with random byte and
token mutations (numbers -> nan/inf/huge/empty, keywords, dropped and repeated lines), plus structurally
generated skeleton maps. The contract: a reader returns consistent arrays or raises a GaipError with a
message. The long run is `python -m gaip_blender fuzz`.
"""
from hypothesis import given
from hypothesis import strategies as st

from fuzz_support import OPS, assert_contract, check_mutated, fuzz_settings, WORKDIR
from gaip_mocap.gaip_blender.errors import GaipError
from gaip_mocap.mocap_data.motion.maps import LANDMARKS, parse_map
from gaip_mocap.gaip_blender.skeleton import JOINT_NAMES


@fuzz_settings(100)
@given(st.integers(0, 9), OPS)
def test_bvh_mutations(seed, ops):
    check_mutated("bvh", seed, ops)


@fuzz_settings(40)
@given(st.integers(0, 9), OPS)
def test_bvh_retarget_mutations(seed, ops):
    check_mutated("bvh_retarget", seed, ops)


@fuzz_settings(80)
@given(st.integers(0, 9), OPS)
def test_asf_mutations(seed, ops):
    check_mutated("asf", seed, ops)


@fuzz_settings(60)
@given(st.integers(0, 9), OPS)
def test_amc_mutations(seed, ops):
    check_mutated("amc", seed, ops)


@fuzz_settings(60)
@given(st.integers(0, 9), OPS)
def test_expmap_mutations(seed, ops):
    check_mutated("expmap", seed, ops)


@fuzz_settings(60)
@given(st.integers(0, 9), OPS)
def test_expmap_skeleton_mutations(seed, ops):
    check_mutated("expmap_skeleton", seed, ops)


@fuzz_settings(80)
@given(st.integers(0, 9), OPS)
def test_skeleton_map_mutations(seed, ops):
    check_mutated("skeleton_map", seed, ops)


@fuzz_settings(60)
@given(st.integers(0, 9), OPS)
def test_model_card_mutations(seed, ops):
    check_mutated("model_card", seed, ops)


ANY_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=6),
                        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                                    max_size=3), max_leaves=6)
MAP_DOCS = st.fixed_dictionaries({}, optional={
    "format": st.sampled_from(["gaip-skeleton-map", "other"]) | ANY_JSON,
    "version": st.sampled_from([1, "1", 2, 1.5, None, "x"]) | ANY_JSON,
    "joints": st.dictionaries(st.sampled_from(list(JOINT_NAMES) + ["nope"]), st.text(max_size=5) | ANY_JSON,
                              max_size=6) | ANY_JSON,
    "rest": st.sampled_from(["zero", "synthesize", "auto", "x"]) | st.fixed_dictionaries(
        {"tpose_frame": st.integers(-3, 3) | ANY_JSON}) | ANY_JSON,
    "units": st.sampled_from(["auto", "m", "cm", "inch"]) | st.floats() | ANY_JSON,
    "up": st.sampled_from(["auto", "+y", "-z", "y"]) | ANY_JSON,
    "hand_landmarks": st.dictionaries(st.sampled_from(list(LANDMARKS) + ["bad"]), st.text(max_size=4),
                                      max_size=3) | ANY_JSON,
    "name": ANY_JSON,
})


@fuzz_settings(150)
@given(MAP_DOCS | ANY_JSON)
def test_skeleton_map_documents(doc):
    """parse_map on any JSON document: a SkeletonMap or an InputError, never a TypeError."""
    try:
        smap = parse_map(doc, "fuzz.json")
        smap.resolve(list(JOINT_NAMES))
    except GaipError as exc:
        assert str(exc)


def test_targets_accept_their_seeds():
    from gaip_mocap.devtools.fuzz_targets import TARGETS, seeds
    for name in ("bvh", "bvh_retarget", "asf", "amc", "expmap", "expmap_skeleton", "skeleton_map", "model_card"):
        for data in seeds(name):
            if name in ("skeleton_map", "model_card"):
                assert_contract(name, data)
            else:
                TARGETS[name].run(data, WORKDIR)
