"""The collector's view after pipeline.common.peak.trim: what survives a trim is not scanned again."""
import gc
import weakref

from pipeline.common import peak


class Node:
    def __init__(self):
        self.me = self   # a reference cycle: only the collector frees it


def test_trim_frees_cycles_and_keeps_its_survivors_out_of_later_collections(monkeypatch):
    monkeypatch.setattr(peak, "_SETTLED", False)
    try:
        peak.settle()
        kept = [Node() for _ in range(20_000)]      # survives the trim (a task's imports, say)
        dropped = Node()
        gone = weakref.ref(dropped)
        del dropped
        tracked_before = len(gc.get_objects())
        peak.trim()
        assert gone() is None                        # the cycle made before the trim is freed by it
        assert tracked_before >= 20_000 > 1_000 > len(gc.get_objects())   # the survivors are out of view
        assert all(k.me is k for k in kept[:10])     # and still alive
    finally:
        gc.unfreeze()
