"""The soak command's machinery on a 12-session-second run at speed 4 (~3 s): the ledger adds up,
every emitted frame is recorded, the take reads back intact. The real figures come from
`python -m gaip_blender soak` (docs/reliability.md)."""
import pytest

from gaip_mocap.devtools.commands.soak import report, soak


pytestmark = pytest.mark.realtime


@pytest.mark.parametrize("protocol", ["gaip", "hipnuc"])
def test_short_soak_ledger_adds_up(protocol):
    r = soak(minutes=0.2, speed=4, protocol=protocol, progress=lambda line: None)
    assert r["protocol"] == protocol
    s, f = r["samples"], r["frames"]
    assert s["on_wire"] > 0.9 * 12 * 60 * 6 * 0.9
    assert s["lost"] == sum(s["explained"].values()) + s["unexplained"]
    assert s["unexplained"] <= 0.01 * s["on_wire"]
    assert f["emitted"] == f["recorded"] == f["in_take_file"] and f["callback_errors"] == 0
    assert f["take_damaged_records"] == 0 and f["take_complete"]
    assert f["valid_samples_in_take"] == f["fresh_samples"]
    assert any("UNEXPLAINED" in line for line in report(r))
