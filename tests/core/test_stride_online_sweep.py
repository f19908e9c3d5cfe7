"""devtools.stride_online_sweep's choice: the lowest selection drift among the horizons whose guards rise by
at most max_rise over no online scaling (skating may rise further while it stays at or under 0 cm/s)."""
from gaip_mocap.devtools.stride_online_sweep import choose

OFF = (None, {"train": 10.0, "bd": 22.0}, {"val": (15.0, 1.0), "bd": (26.0, -1.0)})


def test_the_lowest_drift_within_the_guards_is_chosen():
    rows = [OFF,
            (0.5, {"train": 9.9, "bd": 21.5}, {"val": (15.2, 1.2), "bd": (26.0, -1.0)}),
            (0.75, {"train": 9.8, "bd": 21.0}, {"val": (15.4, 1.4), "bd": (26.0, -1.0)}),
            (1.0, {"train": 9.7, "bd": 20.9}, {"val": (15.4, 1.6), "bd": (26.0, -1.0)})]   # val skate +0.6: out
    assert choose(rows, 0.5) == 0.75
    assert choose(rows, 0.7) == 1.0


def test_skating_may_rise_while_it_stays_at_or_under_zero():
    rows = [OFF, (0.75, {"train": 9.0, "bd": 20.0}, {"val": (15.1, 1.1), "bd": (26.1, 0.0)})]   # bd skate +1.0
    assert choose(rows, 0.5) == 0.75


def test_off_when_nothing_passes_or_nothing_beats_it():
    worse = [OFF, (0.75, {"train": 10.5, "bd": 22.0}, {"val": (15.0, 1.0), "bd": (26.0, -1.0)})]
    assert choose(worse, 0.5) is None
    guarded = [OFF, (0.75, {"train": 5.0, "bd": 5.0}, {"val": (16.0, 1.0), "bd": (26.0, -1.0)})]   # drift +1.0
    assert choose(guarded, 0.5) is None
