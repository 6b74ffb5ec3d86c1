"""Recorded messages against today's definitions: what a live subscriber of this package could read.

A bag keeps the definitions it was recorded with, and offline replay decodes with those; a
live subscriber (the learner over DDS) has only today's. When a message type has changed since
a recording (RewardGrid gained ``info``, LearnerStatus and Demonstration gained fields), its
recorded CDR may not decode with today's type, and a subscriber drops it without a word. Both
replays ask here, per message on the topics whose stored definition is not today's
(BagReader.changed_definitions): a message that today's type cannot read is warned about once
per topic (topic, type, why) and counted, so an old bag no longer replays into nothing.

One upgrade is known: Demonstration and PathDemonstration gained a trailing ``string
request_id``; a recording without it gets an empty one appended, which today's type reads.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

from .reader import UNNAMED_CHANGE, BagMessage, BagReader
from .typestore import DEMONSTRATION, PATH_DEMONSTRATION, get_lirl_typestore

__all__ = ["GAINED_REQUEST_ID", "TodayTypes", "decode_problem", "with_empty_request_id"]

log = logging.getLogger(__name__)

#: Types that gained a trailing `string request_id` (with active requests): a bag recorded
#: before carries CDR without it, which today's readers cannot take.
GAINED_REQUEST_ID = frozenset({DEMONSTRATION, PATH_DEMONSTRATION})


def with_empty_request_id(raw: bytes) -> bytes:
    """CDR of a message recorded without its trailing string request_id, with an empty one:
    padding to 4 bytes, the length 1 (the terminating NUL) and the NUL."""
    order = "<" if raw[1] & 1 else ">"
    body = len(raw) - 4 - (raw[3] & 3)  # the encapsulation options' low bits: end padding
    pad = (-body) % 4
    return raw[: 4 + body] + b"\0" * pad + struct.pack(f"{order}I", 1) + b"\0"


def decode_problem(raw: bytes, msgtype: str) -> str:
    """Why today's ``msgtype`` cannot decode ``raw`` ("" when it can): rosbags with the
    package's .msg files, which reads the same CDR rclpy's type support does."""
    try:
        get_lirl_typestore().deserialize_cdr(raw, msgtype)
    except Exception as err:  # noqa: BLE001 - any failure to decode is the answer
        return str(err) or type(err).__name__
    return ""


class TodayTypes:
    """Checks a bag's messages against today's types; warns once per topic, counts per topic.

    ``consequence`` says in the warning what the replay does with such a message (DDS replay
    does not publish it, offline replay reads it with the bag's own definition).
    """

    def __init__(self, reader: BagReader, bag: Path, consequence: str) -> None:
        self.changed = reader.changed_definitions()  # topic -> how its definition changed
        self.bag = bag
        self.consequence = consequence
        self.undecodable: dict[str, int] = {}  # topic -> messages today's type cannot read
        self.reasons: dict[str, str] = {}  # topic -> the first one's reason

    def today_bytes(self, message: BagMessage) -> bytes | None:
        """The message's CDR as today's type reads it (the recorded bytes, or upgraded), or
        None when today's type cannot read it (counted; the topic's first one warned about)."""
        if message.topic not in self.changed:
            return message.raw
        problem = decode_problem(message.raw, message.msgtype)
        if not problem:
            return message.raw
        if message.msgtype in GAINED_REQUEST_ID and len(message.raw) >= 4:
            upgraded = with_empty_request_id(message.raw)
            if not decode_problem(upgraded, message.msgtype):
                return upgraded
        topic = message.topic
        self.undecodable[topic] = self.undecodable.get(topic, 0) + 1
        if topic not in self.reasons:
            changed = self.changed[topic]
            self.reasons[topic] = why = changed if changed != UNNAMED_CHANGE else (
                f"{changed}: {problem}")
            log.warning("%s: %s: a recorded %s does not decode with today's definition "
                        "(recorded before the type changed: %s); %s", self.bag, topic,
                        message.msgtype, why, self.consequence)
        return None
