"""Shared bits of the fixed-seed fuzz tests (tests/core/test_fuzz_*.py): the mutation-op strategy and
one assertion. Inputs and targets come from devtools/fuzz_targets.py, the same ones the
long run (`python -m gaip_blender fuzz`) uses."""
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from gaip_mocap.devtools.fuzz_targets import N_OPS, TARGETS, mutated

WORKDIR = Path(tempfile.mkdtemp(prefix="gaip-fuzz-test-"))

OPS = st.lists(st.tuples(st.integers(0, N_OPS - 1), st.floats(0, 1, exclude_max=True),
                         st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=6)


def fuzz_settings(n):
    """Fixed seed (derandomize), n examples, no deadline (the shared CPU is noisy), no database."""
    return settings(derandomize=True, max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def assert_contract(name, data):
    res = TARGETS[name].check(data, WORKDIR)
    assert res is None, f"{name}: {res[1]} (input {len(data)} bytes: {data[:120]!r})"


def check_mutated(name, seed, ops, fix=True):
    assert_contract(name, mutated(name, seed, ops, fix))
