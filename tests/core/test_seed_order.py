"""models.seed_order: the reference's cell-by-cell wins per seed, and whether the verdict holds for every seed."""
from gaip_mocap.models.seed_order import cells, order, verdicts


def test_cells_reads_every_split_mode_and_metric():
    result = {"val": {"offline": {"sip_deg": {"mean": 30.0}, "ang_deg": {"mean": 12.0}, "pos_cm": {"mean": 9.0},
                                  "jitter": {"mean": 5.0}, "mesh_cm": None},
                      "online": {"pos_cm": {"mean": 9.5}}}}
    c = cells(result, ["val", "crosslab"])
    assert c[("val", "offline", "ang_deg")] == 12.0 and c[("val", "online", "pos_cm")] == 9.5
    assert len(c) == 5 and not any(k[0] == "crosslab" for k in c)


def test_order_counts_the_cells_the_reference_is_lower_in_and_checks_every_seed():
    a, b = ("val", "offline", "pos_cm"), ("val", "offline", "ang_deg")
    figures = {"ref": {0: {a: 9.0, b: 12.0}, 1: {a: 9.0, b: 12.0}},
               "steady": {0: {a: 10.0, b: 13.0}, 1: {a: 9.5, b: 12.5}},      # worse with both seeds
               "flips": {0: {a: 10.0, b: 13.0}, 1: {a: 8.0, b: 11.0}}}       # worse, then better
    wins = order(figures, "ref")
    assert "ref" not in wins
    assert wins["steady"] == {0: (2, 2), 1: (2, 2)} and wins["flips"] == {0: (2, 2), 1: (0, 2)}
    v = verdicts(wins)
    assert v["steady"] == ({0: True, 1: True}, True)
    assert v["flips"] == ({0: True, 1: False}, False)
    # a tie is not a win, and half the cells is not "most"
    figures["tie"] = {0: {a: 9.0, b: 13.0}, 1: {a: 9.0, b: 13.0}}
    assert order(figures, "ref")["tie"][0] == (1, 2) and not verdicts(order(figures, "ref"))["tie"][0][0]
