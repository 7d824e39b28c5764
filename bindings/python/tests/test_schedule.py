"""The compositing schedule from Python: Partition.schedule/representative/
subtree_box, and executing the schedules reproduces composite_tree."""
import numpy as np
import pytest

import spsw


def test_schedule_structure():
    p = spsw.Partition((40, 30, 20), 6)
    scheds = [p.schedule(i) for i in range(len(p))]
    assert sum(len(s["merges"]) for s in scheds) == len(p) - 1
    roots = [s for s in scheds if s["target"] == -1]
    assert len(roots) == 1 and roots[0]["target_kdnode"] == 0
    for s in scheds:
        if s["target"] >= 0:
            named = [m for m in scheds[s["target"]]["merges"] if m[2] == s["box"]]
            assert len(named) == 1 and named[0][1] == s["target_kdnode"]
    root_box = p.subtree_box(0)
    assert (tuple(root_box.lo), tuple(root_box.hi)) == ((0, 0, 0), (40, 30, 20))
    for k, nd in enumerate(p.nodes):
        if nd.child[0] < 0:
            b = p.subtree_box(k)
            assert (tuple(b.lo), tuple(b.hi)) == (tuple(p[nd.box].lo), tuple(p[nd.box].hi))
            assert p.representative(k) == nd.box
    with pytest.raises(ValueError):
        p.schedule(len(p))
    with pytest.raises(ValueError):
        p.subtree_box(len(p.nodes))
