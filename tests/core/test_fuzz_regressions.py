"""Every input a fuzzer ever broke a reader with (tests/fixtures/fuzz/<target>/<sha1>.<ext>, the
.txt beside each says what it did) is replayed: it must now give a GaipError with a message (or a
good result), and stay within a small memory budget (two of them were allocation bombs)."""
import tracemalloc

import pytest

from gaip_mocap.devtools.fuzz_targets import TARGETS, finding_files
from fuzz_support import WORKDIR

FILES = finding_files()
MEMORY_BUDGET = 64 << 20  # bytes of Python/numpy allocations one replay may peak at


def test_there_are_regression_fixtures():
    assert len(FILES) >= 10, "tests/fixtures/fuzz lost its fixtures"


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_finding_stays_fixed(path):
    target = TARGETS[path.parent.name]
    tracemalloc.start()
    try:
        res = target.check(path.read_bytes(), WORKDIR)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    note = path.with_name(path.name + ".txt")
    assert res is None, f"{path.name} ({note.read_text() if note.exists() else ''}) -> {res[1]}"
    assert peak < MEMORY_BUDGET, f"{path.name}: replay peaked at {peak / 1e6:.0f} MB"
