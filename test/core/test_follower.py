"""core.online.follower: the start cells a demonstrator or driver takes from a learner's requests
(no ROS: requests are any objects with the message's fields)."""

from __future__ import annotations

import threading
from types import SimpleNamespace

from lirl_ros.core.online.follower import RequestFollower


def request(cells: list[int], world_id: str = "w", request_id: str = "r",
            scores: list[float] | None = None) -> SimpleNamespace:
    """A DemonstrationRequest as any reader decodes it (attributes only)."""
    return SimpleNamespace(world_id=world_id, request_id=request_id, start_cells=cells,
                           scores=[1.0] * len(cells) if scores is None else scores,
                           proficiency=float("nan"), header=SimpleNamespace(frame_id="map"))


def test_a_request_naming_cells_past_the_world_is_dropped_not_followed() -> None:
    follower = RequestFollower()
    assert follower.receive(request([3, 999], scores=[1.0, 0.5]), "", None) == ""  # no world yet
    assert follower.next_start("w", 64) is None  # 999 is outside a 64-cell world
    assert follower.next_start("w", 64) is None


def test_starts_go_round_the_cells_until_the_next_request() -> None:
    follower = RequestFollower()
    assert follower.next_start("w", 16) is None  # nothing asked yet
    assert follower.receive(request([5, 2, 9]), "w", 16) == ""
    starts = [follower.next_start("w", 16) for _ in range(7)]
    assert starts == [("r", 5), ("r", 2), ("r", 9), ("r", 5), ("r", 2), ("r", 9), ("r", 5)]
    assert follower.answered == 7 and follower.received == 1
    assert follower.receive(request([1], request_id="r2"), "w", 16) == ""
    assert follower.next_start("w", 16) == ("r2", 1) and follower.answered == 1


def test_a_request_for_another_world_gives_no_start() -> None:
    follower = RequestFollower()
    assert follower.receive(request([4], world_id="old"), "new", 16) == ""
    assert follower.next_start("new", 16) is None
    assert follower.next_start("old", 16) == ("r", 4)


def test_unusable_or_outside_requests_are_refused_with_the_reason() -> None:
    follower = RequestFollower()
    assert follower.receive(request([1, 2], scores=[1.0]), "w", 16).startswith("unusable: ")
    assert "outside the world" in follower.receive(request([-1]), "w", 16)
    assert "outside the world" in follower.receive(request([16]), "w", 16)
    assert follower.received == 0 and follower.next_start("w", 16) is None
    assert follower.receive(request([]), "w", 16) == ""  # an empty request: taken, no starts
    assert follower.received == 1 and follower.next_start("w", 16) is None


def test_starts_taken_from_several_threads_are_each_handed_out_once() -> None:
    follower = RequestFollower()
    follower.receive(request(list(range(8))), "w", 8)
    taken: list[int] = []
    lock = threading.Lock()

    def take() -> None:
        for _ in range(100):
            _, cell = follower.next_start("w", 8)
            with lock:
                taken.append(cell)

    threads = [threading.Thread(target=take) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert follower.answered == 400 and sorted(taken) == sorted(list(range(8)) * 50)
