"""A joint fit's per-world likelihood terms on an existing Dask cluster (``--cluster ADDRESS``).

The union of many maps is one MDP whose likelihood is the sum of the worlds' (core.engine.split):
each world's block (its MDP, its share of the demonstrations, its solvers' state) is built once
on a worker and evaluated there at every evaluation of the objective, while the reward model
(LIRL's GP: the reward at the inducing points, its hyperparameter gradients and priors) stays in
this process. Blocks are placed on the workers by size (the largest first, each on the least
loaded worker) and stay where they were built: a block's evaluation goes to the worker that
holds it, so its warm start and LU factor are there. Every block's spec stays here too: a
block on a worker that is lost is built again from it (by the scheduler, which holds its task,
or here, where a failure reached the caller), and the evaluation is tried again with the warm
values this process keeps, so a lost worker costs time, never the fit.

As the sweeps' --cluster (runs.table2), the workers import lirl_ros by name: they need the same
lirl_ros. Dask is imported only here, only when a cluster is asked for.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from typing import Any

from lirl_ros.core.engine.split import (
    BlockInfo,
    BlockRequest,
    BlockResult,
    BlockSpec,
    BlockTerms,
)
from lirl_ros.core.worlds.union import WorldUnion, by_world
from lirl_ros.runs import table2
from lirl_ros.runs.table2 import ClusterError

__all__ = ["ATTEMPTS", "ClusterError", "DaskBlocks", "connect", "on_cluster"]

#: How often one evaluation is tried after losing blocks (workers) before the fit gives up.
ATTEMPTS = 4


def connect(address: str, timeout: float | None = None) -> Any:
    """A distributed.Client of the scheduler at `address` with at least one worker, waiting
    at most `timeout` (table2.CLUSTER_TIMEOUT, as the sweeps) for each; ClusterError naming
    the address where it cannot be reached or has no worker."""
    from distributed import Client

    timeout = table2.CLUSTER_TIMEOUT if timeout is None else timeout  # read at call time
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(f"cannot reach the Dask scheduler at {address}: {error}") from error
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError) as error:
        client.close()
        raise ClusterError(f"the Dask scheduler at {address} has no worker (waited "
                           f"{timeout:g} s)") from error
    return client


def _build(spec: BlockSpec) -> BlockTerms:
    return BlockTerms(spec)


def _on_worker(blocks: list[BlockTerms], requests: list[BlockRequest | None]
               ) -> tuple[str, float, list[BlockInfo | BlockResult]]:
    """One worker's share of a call: the address it ran on (not the intended one: some block
    had moved), the CPU seconds its blocks took there (its thread's: what a loaded machine's
    other work does not inflate), and each block's info (request None) or result."""
    from distributed import get_worker

    started = time.thread_time()
    answers = [b.info if r is None else b.evaluate(r) for b, r in zip(blocks, requests,
                                                                     strict=True)]
    return get_worker().address, time.thread_time() - started, answers


@dataclass
class _Placed:
    """One set of terms on the cluster: each block's spec (kept here), its future and the
    worker it was placed on."""

    specs: list[BlockSpec]
    workers: list[str]
    futures: list[Any] = field(default_factory=list)
    rebuilt: int = 0  # blocks built again here after a loss
    calls: int = 0  # calls answered
    seconds: float = 0.0  # the calls' wall time here
    worker_seconds: float = 0.0  # the blocks' CPU time on the workers, all summed


class DaskBlocks:
    """A core.engine.split.BlockRunner on a Dask cluster (see the module docstring)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.placed: dict[str, _Placed] = {}

    def _place(self, specs: Sequence[BlockSpec]) -> list[str]:
        """A worker for each block: the largest blocks first, each to the least loaded."""
        workers = sorted(self.client.scheduler_info(n_workers=-1)["workers"])
        if not workers:
            raise ClusterError("the Dask cluster has no worker left")
        load = dict.fromkeys(workers, 0)
        chosen = [""] * len(specs)
        for k in sorted(range(len(specs)), key=lambda k: -specs[k].mdp.n_states):
            worker = min(workers, key=lambda w: load[w])
            chosen[k] = worker
            load[worker] += specs[k].mdp.n_states
        return chosen

    def _submit_block(self, key: str, k: int, spec: BlockSpec, worker: str) -> Any:
        # The spec is in the task: the scheduler can build the block again on another worker.
        return self.client.submit(_build, spec, key=f"lirl-block-{key}-{k}-{uuid.uuid4().hex}",
                                  workers=[worker], allow_other_workers=True)

    def build(self, key: str, specs: Sequence[BlockSpec]) -> list[BlockInfo]:
        placed = _Placed(list(specs), self._place(specs))
        placed.futures = [self._submit_block(key, k, spec, worker) for k, (spec, worker)
                          in enumerate(zip(placed.specs, placed.workers))]
        self.placed[key] = placed
        return self._call(key, [None] * len(specs))

    def evaluate(self, key: str, requests: Sequence[BlockRequest]) -> list[BlockResult]:
        return self._call(key, list(requests))

    def _call(self, key: str, requests: list[Any]) -> list[Any]:
        """Each block's info (request None) or result, one task per worker for the blocks it
        holds (a task costs more than a small block's solve); blocks lost with their worker
        are built again from their specs and the call tried again."""
        from distributed import KilledWorker

        placed = self.placed[key]
        failure: Exception | None = None
        started = time.perf_counter()
        for _ in range(ATTEMPTS):
            batches: dict[str, list[int]] = {}
            for k, worker in enumerate(placed.workers):
                batches.setdefault(worker, []).append(k)
            futures = [self.client.submit(_on_worker, [placed.futures[k] for k in ks],
                                          [requests[k] for k in ks], workers=[worker],
                                          allow_other_workers=True, pure=False)
                       for worker, ks in batches.items()]
            try:
                answers = self.client.gather(futures)
            except (KilledWorker, CancelledError) as error:
                failure = error
                self.client.cancel(futures)
                self._rebuild(key, placed)
                continue
            results: list[Any] = [None] * len(requests)
            for ks, (ran_on, seconds, answer) in zip(batches.values(), answers):
                placed.worker_seconds += seconds
                for k, result in zip(ks, answer):
                    results[k] = result
                    # Elsewhere than asked (its worker lost): the blocks are there now.
                    placed.workers[k] = ran_on
            placed.calls += 1
            placed.seconds += time.perf_counter() - started
            return results
        raise ClusterError(f"the cluster lost the likelihood's blocks {ATTEMPTS} times in one "
                           f"call (last: {type(failure).__name__}: {failure})")

    def _locate(self, placed: _Placed) -> None:
        """Each block's worker as the scheduler has it now (the next calls go there)."""
        held = self.client.who_has(placed.futures)
        for k, future in enumerate(placed.futures):
            workers = held.get(future.key) or ()
            if workers and placed.workers[k] not in workers:
                placed.workers[k] = sorted(workers)[0]

    def _rebuild(self, key: str, placed: _Placed) -> None:
        """Each block whose future is no longer alive (cancelled, lost, failed with its
        worker) submitted again from its spec, on the workers there are now; the others
        looked up where they are."""
        dead = [k for k, f in enumerate(placed.futures) if f.status in ("cancelled", "lost",
                                                                           "error")]
        if not dead:
            self._locate(placed)
            return
        workers = self._place([placed.specs[k] for k in dead])
        for k, worker in zip(dead, workers):
            placed.futures[k] = self._submit_block(key, k, placed.specs[k], worker)
            placed.workers[k] = worker
        placed.rebuilt += len(dead)

    def release(self, key: str) -> None:
        placed = self.placed.pop(key, None)
        if placed is not None:
            self.client.cancel(placed.futures)


def on_cluster(union: WorldUnion, client: Any) -> Any:
    """core.worlds.union.by_world with each world's terms on the cluster of `client`
    (connect)."""
    return by_world(union, DaskBlocks(client))
