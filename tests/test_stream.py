"""Scans filtered one at a time: the stream gives what the pre-filter gives, lazily."""

from __future__ import annotations

from typing import Any

import numpy as np

from reflectfilter.prefilter.pipeline import PreFilter
from reflectfilter.sim import load_scene, simulate
from reflectfilter.stream import StreamFilter


def test_stream_filter_equals_prefilter_and_is_lazy() -> None:
    scans = [simulate(load_scene("paper-mirror"), seed=i).scan for i in range(2)]
    stream = StreamFilter()
    seen: list[int] = []

    def source() -> Any:
        for i, s in enumerate(scans):
            seen.append(i)
            yield i, s

    run = stream.run(source())
    assert seen == []  # nothing read before asked
    types: list[str] = []
    for key, labelled, result in run:
        alone = PreFilter().process(scans[key])
        np.testing.assert_array_equal(labelled.fields["label"], alone.labels)
        types += [o.type.value for o in alone.objects]
        assert len(labelled) == len(scans[key]) and result.labels is labelled.fields["label"]
    assert stream.scans == 2 and stream.points == sum(len(s) for s in scans)
    assert stream.rate > 0
    assert types and stream.objects == {t: types.count(t) for t in set(types)}
