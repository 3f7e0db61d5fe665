"""Location tokens: hand-worked encodings, the half-bin round trip, and fuzzing of parse_paths."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vamos_sim.planner import (
    HALF_BIN,
    encode_path,
    from_bin,
    goal_prompt,
    parse_paths,
    to_bin,
    to_normalised,
    to_pixels,
)

unit = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


def test_binning_hand_worked() -> None:
    assert to_bin([0.0, 0.5, 1.0, 0.999, 1 / 1024, 1 / 1024 - 1e-12]).tolist() == [
        0,
        512,
        1023,
        1022,
        1,
        0,
    ]
    assert to_bin([-0.2, 1.7]).tolist() == [0, 1023]
    assert from_bin([0, 1023]).tolist() == [0.5 / 1024, 1023.5 / 1024]
    with pytest.raises(ValueError, match="finite"):
        to_bin([np.nan])
    with pytest.raises(ValueError, match="1023"):
        from_bin([1024])


def test_goal_prompt_matches_the_paper() -> None:
    assert goal_prompt(0.5, 300 / 1024) == "Navigate to x=<loc0512>, y=<loc0300>"
    assert (
        goal_prompt(0.5, 300.5 / 1024, "Stay on the right of the people.")
        == "Navigate to x=<loc0512>, y=<loc0300>.Stay on the right of the people."
    )
    assert goal_prompt(0.0, 1.0, "   ") == "Navigate to x=<loc0000>, y=<loc1023>"
    with pytest.raises(ValueError, match=r"1\.5"):
        goal_prompt(1.5, 0.2)


def test_encode_path_is_x_then_y() -> None:
    s = encode_path([[0.0, 1.0], [0.25, 0.75]])
    assert s == "<loc0000><loc1023><loc0256><loc0768>"
    with pytest.raises(ValueError, match="shape"):
        encode_path(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="nan"):
        encode_path([[0.1, np.nan]])


def test_pixels_round_trip() -> None:
    px = to_pixels([[0.5, 0.25]], 640, 480)
    assert px.tolist() == [[320.0, 120.0]]
    assert to_normalised(px, 640, 480).tolist() == [[0.5, 0.25]]
    with pytest.raises(ValueError, match="positive"):
        to_pixels([[0.5, 0.5]], 0, 480)


def test_several_paths_and_separators() -> None:
    a = encode_path(np.full((5, 2), 0.1))
    b = encode_path(np.full((5, 2), 0.9))
    for text in (a + b, a + ";" + b, a + " ; " + b, a + "\n" + b, a + " and then " + b):
        r = parse_paths(text)
        assert len(r.paths) == 2, text
        assert np.allclose(r.paths[0], 0.1, atol=HALF_BIN)
        assert np.allclose(r.paths[1], 0.9, atol=HALF_BIN)
    assert parse_paths(a + ";" + b).dropped == []
    assert parse_paths(a + " and then " + b).dropped == [("stray_text", "and then")]
    # Spaces inside a path do not split it.
    spaced = " ".join(a[i : i + 9] for i in range(0, len(a), 9))
    assert len(parse_paths(spaced).paths) == 1


def test_bad_tokens_keep_their_slot() -> None:
    text = "<loc0100><loc0200><loc1500><loc0300><loc0400><loc0500><loc12><loc0001><loc0600>"
    r = parse_paths(text)
    assert len(r.paths) == 1
    expected = from_bin([[100, 200], [400, 500]])
    assert np.array_equal(r.paths[0], expected)
    assert r.dropped == [
        ("odd_token_count", "<loc0600>"),
        ("out_of_range", "<loc1500><loc0300>"),
        ("malformed_token", "<loc12><loc0001>"),
    ]


def test_short_paths_min_points_and_pad() -> None:
    text = "<loc0100><loc0200><loc0300><loc0400>"
    assert parse_paths(text).paths[0].shape == (2, 2)
    padded = parse_paths(text, pad=True).paths[0]
    assert padded.shape == (5, 2)
    assert np.array_equal(padded[2:], np.repeat(padded[1:2], 3, axis=0))
    r = parse_paths(text, min_points=3)
    assert r.paths == [] and r.dropped == [("too_few_points", text)]
    # k=None keeps a long run whole; k=5 splits 12 points into 5 + 5 + 2.
    long = encode_path(np.linspace(0, 1, 24).reshape(12, 2))
    assert [p.shape[0] for p in parse_paths(long).paths] == [5, 5, 2]
    assert [p.shape[0] for p in parse_paths(long, k=None).paths] == [12]
    with pytest.raises(ValueError, match="k must"):
        parse_paths(text, k=0)


def test_non_string_input_is_data() -> None:
    r = parse_paths(None)  # type: ignore[arg-type]
    assert r.paths == [] and r.dropped[0][0] == "stray_text"


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(unit, unit), min_size=1, max_size=12))
def test_round_trip_within_half_a_bin(points: list[tuple[float, float]]) -> None:
    p = np.array(points, dtype=np.float64)
    r = parse_paths(encode_path(p), k=None, min_points=1)
    assert r.dropped == []
    assert len(r.paths) == 1 and r.paths[0].shape == p.shape
    assert np.max(np.abs(r.paths[0] - p)) <= HALF_BIN + 1e-15


token_like = st.one_of(
    st.integers(0, 1023).map(lambda b: f"<loc{b:04d}>"),
    st.integers(1024, 99999).map(lambda b: f"<loc{b}>"),
    st.sampled_from(["<loc", "loc>", "<loc12>", "<loc-001>", "<loc>", ";", "\n", " ", ">", "<"]),
    st.text(max_size=8),
)


@settings(max_examples=500, deadline=None)
@given(st.lists(token_like, max_size=40).map("".join), st.sampled_from([None, 1, 5]), st.booleans())
def test_parse_never_raises_and_paths_are_valid(text: str, k: int | None, pad: bool) -> None:
    r = parse_paths(text, k=k, pad=pad)
    for path in r.paths:
        assert path.ndim == 2 and path.shape[1] == 2 and path.shape[0] >= 2
        assert np.all((path > 0) & (path < 1))
        if k is not None:
            assert path.shape[0] <= k
            if pad:
                assert path.shape[0] == k
    for reason, fragment in r.dropped:
        assert reason in {
            "stray_text",
            "odd_token_count",
            "out_of_range",
            "malformed_token",
            "too_few_points",
        }
        assert isinstance(fragment, str)
    # Every valid point that survived came from a well-formed token in the text.
    n_valid_tokens = sum(1 for b in range(1024) if f"<loc{b:04d}>" in text)
    if n_valid_tokens == 0:
        assert r.paths == []
    # Nothing vanishes: each token of the text is in a path or in exactly one dropped fragment.
    if not pad:
        in_paths = 2 * sum(len(p) for p in r.paths)
        in_dropped = sum(len(TOKEN.findall(f)) for reason, f in r.dropped if reason != "stray_text")
        assert in_paths + in_dropped == len(TOKEN.findall(text))
        assert all(not TOKEN.search(f) for reason, f in r.dropped if reason == "stray_text")


TOKEN = re.compile(r"<loc[^<>]{0,16}>")
separator = st.sampled_from([";", "\n", " ; ", " then ", ";\n", "\t;\t", "."])
no_tokens = st.text(alphabet=st.characters(blacklist_characters="<"), max_size=12)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.lists(st.tuples(unit, unit), min_size=5, max_size=5), min_size=1, max_size=4),
    st.data(),
)
def test_several_paths_in_noisy_text_are_all_recovered(paths: list, data: st.DataObject) -> None:
    """Model output: paths with separators and stray words around them all come back, in order,
    each within half a bin; only the stray words are reported."""
    pieces = [data.draw(no_tokens)]
    for p in paths:
        pieces += [encode_path(np.array(p)), data.draw(separator)]
    pieces.append(data.draw(no_tokens))
    text = "".join(pieces)
    r = parse_paths(text)
    assert len(r.paths) == len(paths)
    for got, want in zip(r.paths, paths, strict=True):
        assert np.max(np.abs(got - np.array(want))) <= HALF_BIN + 1e-15
    assert {reason for reason, _ in r.dropped} <= {"stray_text"}


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.characters(blacklist_characters="<"), min_size=1, max_size=50))
def test_garbage_without_tokens_is_reported(text: str) -> None:
    r = parse_paths(text)
    assert r.paths == []
    rest = text.replace(";", "")
    if rest and not rest.isspace():
        assert [reason for reason, _ in r.dropped] == ["stray_text"]
    else:
        assert r.dropped == []
