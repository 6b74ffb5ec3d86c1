"""Damaged bags (issue 13): one bad chunk costs that chunk only, and never goes unseen.

Bags are written here with BagWriter (a chunk per flush, 10 demonstrations each), then damaged
in tmp_path the ways the issue found: a zeroed chunk, a bit flip in a chunk's length field or in
its data, in finished and in unfinished (recorder killed) bags. Also the stale-metadata and
lock cases of item 10.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.records import Chunk
from mcap.stream_reader import CRCValidationError, StreamReader
from ruamel.yaml import YAML

from lirl_ros.bags import (
    DEMONSTRATION,
    BagError,
    BagInUseError,
    BagReader,
    BagWriter,
    bag_info,
    bag_state,
    read_bag,
    repair_bag,
    serialize,
)
from lirl_ros.bags.layout import LOCK_NAME, METADATA_NAME
from lirl_ros.bags.playback import open_for_replay
from lirl_ros.cli import main as lirl

sys.path.insert(0, str(Path(__file__).parent))
from test_bags import demo_msg, make_demo  # noqa: E402

TOPIC = "/demonstrations"
PER_CHUNK = 10


def write_bag(path: Path, n: int = 100, *, finish: bool = True) -> Path:
    """n demonstrations, a chunk every PER_CHUNK; unfinished (as after SIGKILL) if not finish."""
    bag = BagWriter(path, flush_interval=None, fsync=False).open()
    bag.add_topic(TOPIC, DEMONSTRATION, "reliable")
    for i in range(n):
        bag.write(TOPIC, make_demo(i)["stamp_ns"], serialize(demo_msg(i), DEMONSTRATION))
        if i % PER_CHUNK == PER_CHUNK - 1:
            bag.flush()
    if finish:
        bag.close()
    else:
        bag._writer = None  # a crash: no summary, no footer, no metadata.yaml
        (path / LOCK_NAME).unlink()
    return path


def mcap_of(bag: Path) -> Path:
    return bag / f"{bag.name}.mcap"


def chunks(path: Path) -> list[tuple[int, int]]:
    """(offset, record length) of every chunk record, walking the top-level records."""
    data, pos, out = path.read_bytes(), 8, []
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            out.append((pos, 9 + length))
        if op in (0x02, 0x0F) or pos + 9 + length > len(data):
            break
        pos += 9 + length
    return out


def damage(path: Path, chunk: int, how: str) -> None:
    """Zero chunk number `chunk`, or flip a bit in its length field or in its data."""
    offset, length = chunks(path)[chunk]
    data = bytearray(path.read_bytes())
    if how == "zero":
        data[offset : offset + length] = bytes(length)
    elif how == "length":
        data[offset + 1 + 1] ^= 0x01  # bit 8 of the length: 256 bytes off
    elif how == "data":
        data[offset + length - 30] ^= 0x10  # inside the last message's payload
    else:
        raise ValueError(how)
    path.write_bytes(bytes(data))


def sequences(bag: Path) -> list[int]:
    return [m.msg.sequence for m in read_bag(bag, [TOPIC])]


def lost_chunk(chunk: int) -> set[int]:
    return set(range(chunk * PER_CHUNK, (chunk + 1) * PER_CHUNK))


# -- item 7: CRCs -----------------------------------------------------------------------------


def test_chunk_crcs_are_written_and_checked_on_read_and_repair(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "crc")
    with mcap_of(bag).open("rb") as fh:
        written = [r for r in StreamReader(fh, validate_crcs=True, emit_chunks=True).records
                   if isinstance(r, Chunk)]
    assert len(written) == 10 and all(c.uncompressed_crc for c in written)
    assert "Chunk CRCs:        all 10 chunks" in str(bag_info(bag))

    damage(mcap_of(bag), 3, "data")  # one bit in a demonstration's payload
    with mcap_of(bag).open("rb") as fh, pytest.raises(CRCValidationError):
        list(StreamReader(fh, validate_crcs=True).records)
    info = bag_info(bag)
    assert info.damaged and "CRC mismatch" in info.damage[0]
    assert info.message_count == 90 and info.topics[TOPIC].lost == 10
    # What reads is exactly what was written: the flipped demonstration is not among it.
    with BagReader(bag) as reader:
        got = [m.msg for m in reader.messages([TOPIC])]
        assert reader.skipped == {TOPIC: 10}
    assert sorted(m.sequence for m in got) == sorted(set(range(100)) - lost_chunk(3))
    for m in got:
        want = demo_msg(m.sequence)
        assert list(m.states) == list(want.states) and m.proficiency == want.proficiency

    report = repair_bag(bag)  # finished, but damaged: repair is needed
    assert report.needed and "damage" in report.reason and report.recovered == 90
    assert not bag_info(bag).damaged and sorted(sequences(bag)) == sorted(
        set(range(100)) - lost_chunk(3))


# -- item 6: a bad chunk costs only itself -------------------------------------------------------


@pytest.mark.parametrize("finish", [True, False], ids=["finished", "unfinished"])
def test_zeroed_chunk_repair_keeps_every_intact_chunk(tmp_path: Path, finish: bool) -> None:
    bag = write_bag(tmp_path / "zero", finish=finish)
    damage(mcap_of(bag), 5, "zero")
    out = tmp_path / "repaired"
    report = repair_bag(bag, output=out)
    assert report.needed and report.recovered == 90, report
    assert report.damaged and report.bytes_skipped > 0
    assert sorted(sequences(out)) == sorted(set(range(100)) - lost_chunk(5))


@pytest.mark.parametrize("finish", [True, False], ids=["finished", "unfinished"])
def test_length_field_bit_flip_loses_nothing_with_crcs(tmp_path: Path, finish: bool) -> None:
    """The chunk's own sizes and its CRC vouch for its data: all 100 messages survive."""
    bag = write_bag(tmp_path / "flip", finish=finish)
    damage(mcap_of(bag), 2, "length")
    report = repair_bag(bag, output=tmp_path / "repaired")
    assert report.recovered == 100, report
    assert sorted(sequences(tmp_path / "repaired")) == list(range(100))


def test_length_and_data_damage_in_one_unfinished_bag(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "both", finish=False)
    damage(mcap_of(bag), 2, "data")
    damage(mcap_of(bag), 6, "zero")
    report = repair_bag(bag, output=tmp_path / "repaired")
    assert report.recovered == 80 and len(report.damaged) == 2, report
    assert sorted(sequences(tmp_path / "repaired")) == sorted(
        set(range(100)) - lost_chunk(2) - lost_chunk(6))


def test_info_and_repair_cli_report_a_damaged_finished_bag(tmp_path: Path, capsys) -> None:
    bag = write_bag(tmp_path / "cli")
    damage(mcap_of(bag), 4, "zero")
    assert lirl(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "DAMAGED" in out and "Messages:          90" in out and "10 messages skipped" in out
    assert lirl(["bag", "info", "--json", str(bag)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["damage"] and doc["message_count"] == 90
    assert lirl(["bag", "repair", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "nothing to repair" not in out and "recovered 90 messages" in out
    assert lirl(["bag", "info", str(bag)]) == 0
    assert "DAMAGED" not in capsys.readouterr().out


def test_open_for_replay_skips_and_counts_damaged_chunks(tmp_path: Path) -> None:
    finished = write_bag(tmp_path / "finished")
    damage(mcap_of(finished), 7, "zero")
    with open_for_replay(finished) as opened:
        assert len(list(opened.reader.messages(decode=False))) == 90
        assert opened.reader.skipped == {TOPIC: 10}
        assert "damaged bag; 10 messages in unreadable chunks skipped" in opened.note

    unfinished = write_bag(tmp_path / "unfinished", finish=False)
    damage(mcap_of(unfinished), 7, "zero")
    before = mcap_of(unfinished).read_bytes()
    with open_for_replay(unfinished) as opened:
        assert len(list(opened.reader.messages())) == 90
        assert "90 messages it holds in intact chunks, skipping 1 damaged part" in opened.note
    assert mcap_of(unfinished).read_bytes() == before


def test_offline_replay_skips_damaged_chunks_with_a_count(tmp_path: Path, capsys) -> None:
    from test_replay import Problem

    problem = Problem(n_expert=40, n_inverted=10)
    bag = tmp_path / "learn"
    from rclpy.serialization import serialize_message

    with BagWriter(bag, flush_interval=None, fsync=False) as writer:
        writer.add_topic("/objectworld/world", "lirl_interfaces/msg/ObjectWorld", "latched")
        writer.add_topic(TOPIC, DEMONSTRATION)
        writer.write("/objectworld/world", 1, serialize_message(problem.world_msg))
        for i in range(50):
            writer.write(TOPIC, 10 + i, serialize_message(problem.demo_msg(i)))
            if i % 10 == 9:
                writer.flush()
    damage(mcap_of(bag), 2, "zero")  # demonstrations 10..19
    code = lirl(["replay", str(bag), "--offline", "--refit-every", "0", "--no-progress",
                 "--no-plot", "--out", str(tmp_path / "o")])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "40 demonstrations, 40 accepted" in captured.out
    assert f"unreadable messages on {TOPIC}: 10" in captured.out
    assert "damaged bag" in captured.err


# -- item 10: stale metadata, several files, locks, counts -----------------------------------------


def edit_metadata(bag: Path, edit) -> None:
    yaml = YAML(typ="safe")
    doc = yaml.load((bag / METADATA_NAME).read_text())
    edit(doc["rosbag2_bagfile_information"])
    with (bag / METADATA_NAME).open("w") as fh:
        yaml.dump(doc, fh)


def test_info_counts_come_from_the_file_not_metadata(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "counts", n=30)

    def inflate(info: dict) -> None:
        info["message_count"] = 999
        info["topics_with_message_count"][0]["message_count"] = 999

    edit_metadata(bag, inflate)
    info = bag_info(bag)
    assert info.message_count == 30 and info.topics[TOPIC].count == 30
    assert info.damaged and "metadata.yaml counts disagree" in info.damage[0]


@pytest.mark.parametrize("stale", ["missing file", "sqlite3"])
def test_metadata_naming_a_missing_file_or_sqlite3_is_repaired(tmp_path: Path, stale) -> None:
    bag = write_bag(tmp_path / "stale", n=30)

    def spoil(info: dict) -> None:
        if stale == "sqlite3":
            info["storage_identifier"] = "sqlite3"
            info["relative_file_paths"] = ["stale_0.db3"]
        else:
            info["relative_file_paths"] = ["gone.mcap"]

    edit_metadata(bag, spoil)
    report = repair_bag(bag)
    assert report.needed, report
    assert report.recovered == 30 and sorted(sequences(bag)) == list(range(30))


def test_two_mcap_files_without_metadata_are_not_merged(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "twice", n=20)
    shutil.copy(mcap_of(bag), bag / "copy.mcap")
    (bag / METADATA_NAME).unlink()
    with pytest.raises(BagError, match="copies of one recording"):
        repair_bag(bag)
    with pytest.raises(BagError, match="copies of one recording"), open_for_replay(bag):
        pass


def test_lock_of_a_live_unrelated_process_does_not_block_repair(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "locked", n=20, finish=False)
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        host = socket.gethostname()
        # What a recorder writes now: its start time, which the live PID does not have.
        (bag / LOCK_NAME).write_text(json.dumps({"pid": other.pid, "host": host,
                                                 "start": "another-boot:1"}))
        assert repair_bag(bag, output=tmp_path / "a").recovered == 20
        # An older lock without a start time: cannot tell, so refused unless --force.
        (bag / LOCK_NAME).write_text(json.dumps({"pid": other.pid, "host": host}))
        with pytest.raises(BagInUseError, match="--force"):
            repair_bag(bag, output=tmp_path / "b")
        assert repair_bag(bag, output=tmp_path / "c", force=True).recovered == 20
    finally:
        other.kill()
        other.wait()


def test_the_recorders_own_lock_still_blocks(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / "live", flush_interval=None, fsync=False).open()
    try:
        writer.add_topic(TOPIC, DEMONSTRATION)
        writer.write(TOPIC, 1, serialize(demo_msg(0), DEMONSTRATION))
        writer.flush()
        with pytest.raises(BagInUseError):
            repair_bag(tmp_path / "live", force=True)
        assert json.loads((tmp_path / "live" / LOCK_NAME).read_text())["pid"] == os.getpid()
    finally:
        writer.close()


@pytest.mark.parametrize("where", ["directory", "mcap"])
def test_a_symlink_loop_is_a_bag_error_naming_it(tmp_path: Path, capsys, where: str) -> None:
    from lirl_ros.bags.layout import bag_name

    if where == "directory":
        loop = tmp_path / "a"
        (tmp_path / "b").symlink_to(loop)
        loop.symlink_to(tmp_path / "b")
    else:
        (tmp_path / "bag").mkdir()
        loop = tmp_path / "bag" / "x.mcap"
        (tmp_path / "bag" / "y.mcap").symlink_to(loop)
        loop.symlink_to(tmp_path / "bag" / "y.mcap")
    for ask in (bag_state, bag_name):
        with pytest.raises(BagError, match="symlink loop") as caught:
            ask(loop)
        assert str(caught.value).startswith(str(loop))
    for offline in (["--offline", "--out", str(tmp_path / "out")], []):
        code = lirl(["replay", str(loop), *offline])
        out, err = capsys.readouterr()
        assert code == 2 and "Traceback" not in out + err, err
        assert err == f"lirl: error: {loop}: symlink loop\n", err


@pytest.mark.parametrize("side", [METADATA_NAME, LOCK_NAME])
def test_a_fifo_beside_the_mcap_never_blocks(tmp_path: Path, side: str) -> None:
    """A FIFO (or any non-regular file) named metadata.yaml or the lock is not opened: the bag
    reads as one whose side file is unreadable, at once (in a subprocess with a deadline, so a
    regression fails instead of hanging the suite)."""
    bag = tmp_path / "bag"
    shutil.copytree(Path(__file__).resolve().parents[1] / "bags" / "sample_session", bag)
    (bag / side).unlink(missing_ok=True)
    os.mkfifo(bag / side)
    code = (
        "import sys\n"
        "from lirl_ros.bags import bag_state\n"
        "from lirl_ros.cli import main\n"
        f"state = bag_state({str(bag)!r})\n"
        "print(state.metadata_state, state.recorder)\n"
        f"sys.exit(main(['replay', {str(bag)!r}, '--offline', '--no-plot', '--out', "
        f"{str(tmp_path / 'out')!r}]))\n"
    )
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading the bag blocked on its {side} FIFO")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    expected = "unreadable" if side == METADATA_NAME else "ok"
    assert done.stdout.splitlines()[0] == f"{expected} None", done.stdout
