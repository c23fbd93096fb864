"""The protocol's messages: what is accepted, what is refused with which code, frame bytes."""

from __future__ import annotations

import json

import pytest

from server.live.protocol import (
    Advice,
    Feedback,
    FrameHeader,
    ProtocolError,
    decode_frame,
    encode_frame,
    parse_browser_message,
)

T = 1_765_000_000_000.0


def test_well_formed_messages_parse():
    message = parse_browser_message(
        json.dumps({"type": "feedback", "id": "e1", "value": -1, "t": T, "frame": 12})
    )
    assert message == Feedback(type="feedback", id="e1", value=-1, t=T, frame=12)
    advice = parse_browser_message(json.dumps({"type": "advice", "id": "e2", "action": 2, "t": T}))
    assert isinstance(advice, Advice) and advice.action == 2 and advice.frame is None


@pytest.mark.parametrize(
    ("text", "code"),
    [
        ("{", "bad_json"),
        ("[1, 2]", "bad_message"),
        ('{"t": 1}', "unknown_type"),
        ('{"type": "dance"}', "unknown_type"),
        ('{"type": "feedback", "id": "e", "value": true, "t": 1}', "bad_message"),
        ('{"type": "feedback", "id": "e", "value": 2, "t": 1}', "bad_message"),
        ('{"type": "advice", "id": "e", "action": "left", "t": 1}', "bad_message"),
        ('{"type": "advice", "id": "e", "action": 1.5, "t": 1}', "bad_message"),
        ('{"type": "advice", "id": "e", "action": -1, "t": 1}', "bad_message"),
        ('{"type": "veto", "id": "", "t": 1}', "bad_message"),
        ('{"type": "shown", "seq": 3, "t": -5}', "bad_message"),
        ('{"type": "pong", "id": 1, "t": 1, "extra": 0}', "bad_message"),
        ('{"type": "hello", "token": "short"}', "bad_message"),
    ],
)
def test_bad_messages_are_refused_with_a_code(text, code):
    with pytest.raises(ProtocolError) as caught:
        parse_browser_message(text)
    assert caught.value.code == code
    assert caught.value.message


def test_frame_is_header_length_json_header_and_png():
    header = FrameHeader(
        seq=7,
        phase="training",
        run=2,
        runs=3,
        episode=4,
        episodes=7,
        step=41,
        planned=2,
        overlay={
            "kind": "segments",
            "x": 300,
            "y": 250,
            "size": 60,
            "slots": ["left", "none", "right"],
            "lit": 2,
        },
        interactions_left=None,
        observation=(-0.52, 0.013),
        t=T,
    )
    png = b"\x89PNG\r\n\x1a\n" + b"\x00" * 20
    data = encode_frame(header, png)
    n = int.from_bytes(data[:4], "big")
    assert json.loads(data[4 : 4 + n])["seq"] == 7
    decoded, image = decode_frame(data)
    assert image == png
    assert decoded["overlay"]["lit"] == 2 and decoded["observation"] == [-0.52, 0.013]
    with pytest.raises(ValueError):
        decode_frame(data[:3])
