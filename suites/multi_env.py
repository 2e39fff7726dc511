"""Several environments driven from one policy process, one batched policy call per round.

``v2w eval --envs-per-worker N``: each worker process (or the CLI's own process with
``--workers 0``) keeps N *slots*. A slot is an :class:`~suites.rollout.EpisodeRunner`
of its own (its own env, kept while its consecutive episodes share a task) whose
policy is a shallow ``copy.copy`` of the worker's policy: the episode's ``seed``,
``bind`` and ``reset`` go to the slot's copy, so per-episode state (a sampling
generator, a scripted expert's plan) stays with its environment while the weights
are shared. Every slot plays its episode as a generator
(:meth:`~suites.rollout.EpisodeRunner.episode`) that pauses when it needs a chunk;
once every running episode waits, the policy answers all of them in one
``act_batch(observations, instructions, slots)`` call (or, without ``act_batch``,
each slot's ``act``), and each episode executes its chunk until it asks again.

An episode is the same keyed episode whatever N is: its init state, seeds and
policy seed come from its spec, never from its slot or its neighbours, and its
row is written when it ends, as with one env (so kill -9 loses only episodes in
flight, which a resumed run plays again).
"""

from __future__ import annotations

import copy
import functools
import time
from typing import Callable

from suites.rollout import POLICY_FAULTS, EpisodeRunner
from v2w_envs.chunks import act_each, batches_slots


def check_envs_per_worker(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"envs_per_worker must be a positive integer (1 = one env per policy process), got {value!r}")
    return value


class MultiEnvRunner:
    """``n_envs`` slots around one policy; :meth:`run` plays episodes in them until there are no more."""

    def __init__(self, runner: EpisodeRunner, n_envs: int):
        self.policy = runner.policy
        self.slots = []
        for _ in range(check_envs_per_worker(n_envs)):
            slot = copy.copy(runner)  # same settings (label, checkpoint, video...); an env of its own
            slot._env, slot._env_key = None, None
            slot.policy = copy.copy(runner.policy)
            self.slots.append(slot)

    def close(self) -> None:
        for slot in self.slots:
            slot.close()

    def run(self, take: Callable[[bool], tuple | None], finish: Callable[[object, dict], None]) -> None:
        """Play episodes until ``take`` has no more.

        ``take(block)`` returns the next ``(spec, trial_rank, tag)`` or None (with ``block=False``: none
        right now; with ``block=True``: no more at all); ``finish(tag, row)`` gets each episode's row.
        """
        running: dict[int, tuple] = {}  # slot -> (episode generator, item, (obs, instruction))
        retries_left = [0] * len(self.slots)

        def advance(i: int, episode, item, resume) -> None:
            try:
                request = resume()
            except StopIteration as end:
                row, restart = end.value
                if restart and retries_left[i] > 0:  # a policy error that asks to re-run the episode
                    retries_left[i] -= 1
                    episode = self.slots[i].episode(item[0], item[1])
                    advance(i, episode, item, functools.partial(next, episode))
                    return
                finish(item[2], row)
                return
            running[i] = (episode, item, request)

        def start(i: int, item) -> None:
            retries_left[i] = int(getattr(self.slots[i].policy, "episode_retries", 0) or 0)
            episode = self.slots[i].episode(item[0], item[1])
            advance(i, episode, item, functools.partial(next, episode))

        while True:
            for i in range(len(self.slots)):
                while i not in running:  # an episode that ends before its first chunk frees its slot at once
                    item = take(False)
                    if item is None:
                        break
                    start(i, item)
            if not running:
                item = take(True)
                if item is None:
                    return
                start(0, item)
                continue
            order = sorted(running)
            for i, resume in zip(order, self._answer([running[i] for i in order], order)):
                episode, item, _ = running.pop(i)
                advance(i, episode, item, resume)

    def _answer(self, waiting: list[tuple], order: list[int]) -> list:
        """Each waiting episode's way to resume: its chunk with its policy seconds (its share of a batched
        call), or the policy's exception."""
        episodes = [w[0] for w in waiting]
        requests = [w[2] for w in waiting]
        if not batches_slots(self.policy):  # each slot's own act: a failure is its request's alone
            out = []
            for i, episode, (obs, instruction) in zip(order, episodes, requests):
                t = time.perf_counter()
                try:
                    with self.slots[i]._policy_call("act"):  # --act-timeout, as for one env
                        chunk = self.slots[i].policy.act(obs, instruction)
                    out.append(functools.partial(episode.send, (chunk, time.perf_counter() - t)))
                except POLICY_FAULTS as err:  # thrown into its episode, which records it (sys.exit too)
                    out.append(functools.partial(episode.throw, err))
            return out
        t = time.perf_counter()
        try:
            with self.slots[order[0]]._policy_call("act"):  # one deadline for the batched call
                chunks = act_each(self.policy, [r[0] for r in requests], [r[1] for r in requests],
                                  [self.slots[i].policy for i in order])
        except POLICY_FAULTS as err:  # the batched call failed: every episode in it records the failure
            return [functools.partial(e.throw, err) for e in episodes]
        share = (time.perf_counter() - t) / len(episodes)
        return [functools.partial(e.send, (c, share)) for e, c in zip(episodes, chunks)]


def run_in_this_process(runner: EpisodeRunner, pending: list, ranks: dict, n_envs: int, claim, insert, record):
    """``--workers 0`` with ``--envs-per-worker N``: the pending episodes, in order, N at a time."""
    queue = list(reversed(pending))

    def take(block: bool):
        while queue:
            spec = queue.pop()
            if claim(spec):
                return spec, ranks[spec], spec
        return None

    def finish(spec, row) -> None:
        insert(row)
        record(row["success"], row["error_type"], row["error"])

    multi = MultiEnvRunner(runner, n_envs)
    try:
        multi.run(take, finish)
    finally:
        multi.close()
