"""Episodes played by a second process while this one plays others (``helper_process``, issue 24).

Outside the RL episodes stage 1 keeps one core busy and leaves the other idle: while it collects the ORCA
demonstrations, while it validates every few RL episodes (the actor process has played its episode and
waits) and during the test. The helper takes the second half of those episodes' seeds and this process
plays the first half; the halves are put back in seed order, so the result is the one a single process
gives: every episode is a function of its seed alone (``env.reset(seed=...)``), and the helper decides with
the same network, compiled the same way.

Policies cross the process boundary as :class:`RemotePolicy` (a kind and the weights), never as closures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import torch

from attention_rl.child_process import ChildProcess

POLICY_KINDS = ("greedy", "orca")


@dataclass(frozen=True)
class RemotePolicy:
    """What the helper plays: ``greedy`` (the value network's one-step look-ahead, with ``weights``) or
    ``orca`` (the demonstrator)."""

    kind: str
    weights: dict[str, torch.Tensor] | None = None

    def __post_init__(self) -> None:
        if self.kind not in POLICY_KINDS:
            raise ValueError(f"RemotePolicy.kind must be one of {POLICY_KINDS}, got {self.kind!r}")
        if self.kind == "greedy" and self.weights is None:
            raise ValueError("a greedy RemotePolicy needs the network's weights")


def split_seeds(seeds: Sequence[int]) -> tuple[list[int], list[int]]:
    """(this process's seeds, the helper's): the first half (one more when odd), then the rest."""
    seeds = list(seeds)
    half = (len(seeds) + 1) // 2
    return seeds[:half], seeds[half:]


def _serve(connection: Any, make_env: Callable[..., Any], make_net: Callable[[], torch.nn.Module],
           compile_net: bool) -> None:
    """The helper process: build what a request needs on first use, then play what is asked until told to stop."""
    from attention_rl.evaluate import greedy_policy, orca_policy, run_episode
    from attention_rl.imitation import demonstration_episode
    from attention_rl.rl import compile_decisions

    torch.set_num_threads(1)
    envs: dict[bool, Any] = {}
    net: torch.nn.Module | None = None

    def env_for(evaluation: bool) -> Any:
        if evaluation not in envs:
            envs[evaluation] = make_env(evaluation=evaluation)
        return envs[evaluation]

    while True:
        try:
            request = connection.recv()
        except EOFError:  # the main process is gone (killed)
            return
        if request is None:
            return
        try:
            if request[0] == "demonstrations":
                _, seeds, random_action_prob = request
                env = env_for(False)
                answer: Any = [demonstration_episode(env, s, random_action_prob) for s in seeds]
            else:
                _, policy, seeds, gamma = request
                if policy.kind == "greedy":
                    if net is None:
                        net = make_net().eval()
                        if compile_net:
                            compile_decisions(net)
                    net.load_state_dict(policy.weights)
                    play = greedy_policy(net, gamma)
                else:
                    play = orca_policy()
                env = env_for(True)
                answer = [run_episode(env, play, s, gamma) for s in seeds]
            connection.send(answer)
        except Exception as exc:  # noqa: BLE001 - sent to the main process, which raises it with context
            connection.send(exc)


class EpisodeHelper(ChildProcess):
    """The main process's handle on the helper: submit one request, later take its result.

    ``make_env(evaluation=...)`` builds the training env (demonstrations) or the validation and test env;
    it and ``make_net`` must be picklable (the process is spawned). ``compile_net``: decide through
    ``torch.compile`` as this process does (``algo.rl.compile``), so both halves decide alike."""

    def __init__(self, make_env: Callable[..., Any], make_net: Callable[[], torch.nn.Module],
                 compile_net: bool = False) -> None:
        super().__init__(_serve, (make_env, make_net, compile_net), "stage1-helper", "the helper process")
        self.pending: str | None = None  # what the request in flight plays

    def _submit(self, request: tuple, what: str) -> None:
        if self.pending is not None:
            raise RuntimeError(f"the helper process is still playing {self.pending}")
        self._send(request)
        self.pending = what

    def submit_demonstrations(self, seeds: Sequence[int], random_action_prob: float) -> None:
        self._submit(("demonstrations", [int(s) for s in seeds], float(random_action_prob)),
                     f"{len(seeds)} demonstrations")

    def submit_episodes(self, policy: RemotePolicy, seeds: Sequence[int], gamma: float) -> None:
        weights = None if policy.weights is None else {k: v.detach().clone() for k, v in policy.weights.items()}
        self._submit(("episodes", RemotePolicy(policy.kind, weights), [int(s) for s in seeds], float(gamma)),
                     f"{len(seeds)} {policy.kind} episodes")

    def result(self) -> Any:
        """The answer to the request in flight, waiting for it; the helper's failure is raised here."""
        if self.pending is None:
            raise RuntimeError("nothing was submitted to the helper process")
        what, self.pending = self.pending, None
        return self._receive(f"playing {what}")

    def close(self) -> None:
        self._stop(self.pending is not None)

    def __enter__(self) -> "EpisodeHelper":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
