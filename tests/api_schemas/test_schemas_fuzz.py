"""Hostile input: any value at any leaf is either accepted or refused with a ValidationError
(never another exception, which the service would turn into a 500)."""

from __future__ import annotations

import copy

from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from api_schemas import SimulationRequest, StudyRequest, get_preset

BASES = [get_preset("paper-poly-a1.1").as_json(), get_preset("paper-mono-a2.2").as_json()]


def _leaf_paths(node, path=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaf_paths(value, path + (key,))
    elif isinstance(node, list):
        yield path
        for i, value in enumerate(node):
            yield from _leaf_paths(value, path + (i,))
    else:
        yield path


VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**12, max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
    st.lists(st.floats(min_value=-1.0, max_value=1.0), max_size=4), st.dictionaries(st.text(max_size=3), st.none(), max_size=2),
)


@settings(max_examples=300, deadline=None)
@given(base=st.sampled_from(BASES), data=st.data(), study=st.booleans())
def test_any_leaf_value_is_accepted_or_refused_cleanly(base, data, study):
    body = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(list(_leaf_paths(body))))
        node = body
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = data.draw(VALUES)
    try:
        (StudyRequest if study else SimulationRequest).model_validate(body)
    except ValidationError:
        pass
