"""Time per DDPG update against a bare PyTorch DDPG update on the same networks and batch.

Run:  python benchmarks/update_cost.py [--updates 300] [--repeats 3] [--batch 128]
      [--results docs/results/update_cost.json]

For the ``fast`` networks (64-64, no batch norm) and the paper's 400-300 with batch norm
on actor and critic, on the paper machine, it times in one process:

- ``project``: one update as the training loop runs it
  (:meth:`torchrl_pc.training.run.TrainingRun.update`): prioritized sampling from a
  100k-transition ``TensorDictPrioritizedReplayBuffer``, the loss through
  :func:`torchrl_pc.agents.ddpg.ddpg_update` (both losses, both Adam steps), the
  priority write-back and the soft target update;
- ``given batch``: the same without sampling and priorities (the update on a batch
  already drawn);
- ``before``: the given-batch update as the previous release ran it: ``DDPGLoss``'s own
  forward (``loss.implementation=torchrl``, four parameter swaps per update), TorchRL's
  ``SoftUpdate`` (now: :class:`~torchrl_pc.agents.direct_loss.DirectDDPGLoss` and
  :class:`~torchrl_pc.agents.ddpg.FlatSoftUpdate`, the same numbers);
- ``bare``: the same math in plain PyTorch on the same networks (copies) and the same
  batch: TD(0) target from the target nets, importance-weighted critic MSE, the actor's
  ``-Q(s, pi(s))``, two ``foreach`` Adam steps (the project's), ``|td|`` as the new
  priorities, and a soft update with ``torch._foreach_lerp_``; no TensorDict, no sampling.

Prints the median milliseconds per update over ``--repeats`` timings of ``--updates``
updates each (after a warm-up), and the ratios to ``bare``. The target (issue
"Benchmarks side by side"): ``given batch`` <= 1.2x ``bare``.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import torch

from torchrl_pc.agents import AgentConfig, make_agent
from torchrl_pc.agents.ddpg import ddpg_update, make_loss, make_target_updater
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import paper_machine
from torchrl_pc.training.builders import make_optimizers, make_replay_buffer
from torchrl_pc.training.config import ReplayConfig
from torchrl_pc.training.learner import REPLAY_KEYS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

NETS = {
    "fast 64-64": AgentConfig(),
    "paper 400-300 + BN": AgentConfig(
        actor_hidden=[400, 300],
        critic_hidden=[400, 300],
        actor_batch_norm=True,
        critic_batch_norm=True,
        critic_action_layer=1,
    ),
}
GAMMA, TAU, LR = 0.99, 0.005, 1e-3


def _setup(cfg: AgentConfig, batch: int, *, before: bool = False):
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[1024], seed=0)
    agent = make_agent(env, cfg)
    impl = "torchrl" if before else "direct"
    loss = make_loss(agent, gamma=GAMMA, loss_function="l2", implementation=impl)
    updater = make_target_updater(loss, kind="soft", tau=TAU, hard_every=1, implementation=impl)
    opt_a, opt_c = make_optimizers(loss, actor_lr=LR, critic_lr=LR, critic_weight_decay=0.0)
    rb = make_replay_buffer(ReplayConfig(size=100_000, batch_size=batch), seed=0)
    with torch.no_grad():
        data = env.rollout(98, agent.policy, break_when_any_done=False)
    rb.extend(data.reshape(-1).select(*REPLAY_KEYS))
    agent.actor_net.train(), agent.critic_net.train()
    return agent, loss, updater, opt_a, opt_c, rb


def _timed(fn, n: int, repeats: int) -> float:
    for _ in range(20):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - start) / n * 1e3)
    return statistics.median(times)


def bare_step(nets: dict, batch: dict) -> torch.Tensor:
    """One DDPG update in plain PyTorch; returns the new priorities ``|td|``."""
    actor, critic, actor_t, critic_t = (
        nets["actor"],
        nets["critic"],
        nets["actor_t"],
        nets["critic_t"],
    )
    obs, act, rew, nxt, term, w = (batch[k] for k in ("obs", "act", "rew", "nxt", "term", "w"))
    with torch.no_grad():
        q_next = critic_t(nxt, actor_t(nxt))
        target = rew + GAMMA * (~term) * q_next
    td = critic(obs, act) - target
    loss_value = (w * td.pow(2)).mean()
    loss_actor = -critic(obs, actor(obs)).mean()
    nets["opt_c"].zero_grad(set_to_none=True)
    nets["opt_a"].zero_grad(set_to_none=True)
    loss_value.backward(inputs=nets["critic_params"])
    loss_actor.backward(inputs=nets["actor_params"])
    nets["opt_c"].step()
    nets["opt_a"].step()
    with torch.no_grad():
        torch._foreach_lerp_(nets["target_params"], nets["live_params"], TAU)
    return td.detach().abs()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch {args.batch}")
    print(
        f"{'networks':<20} {'project ms':>11} {'given batch ms':>15} {'before ms':>10} "
        f"{'bare ms':>8} {'project/bare':>13} {'given/bare':>11} {'before/bare':>12}"
    )
    rows = []
    for name, cfg in NETS.items():
        t = measure(cfg, args)
        print(
            f"{name:<20} {t['project']:>11.3f} {t['given']:>15.3f} {t['before']:>10.3f} "
            f"{t['bare']:>8.3f} {t['project'] / t['bare']:>12.2f}x "
            f"{t['given'] / t['bare']:>10.2f}x {t['before'] / t['bare']:>11.2f}x",
            flush=True,
        )
        times = [f"{t[k]:.3f}" for k in ("project", "given", "before", "bare")]
        ratios = [f"{t[k] / t['bare']:.2f}x" for k in ("project", "given", "before")]
        rows.append([name, *times, *ratios])
    if args.results is not None:
        head = ["networks", "project ms", "given batch ms", "before ms", "bare ms",
                "project/bare", "given/bare", "before/bare"]  # fmt: skip
        note = (f"torch threads {torch.get_num_threads()}, batch {args.batch}, median of "
                f"{args.repeats} x {args.updates} updates after a warm-up")  # fmt: skip
        tables = {"updates": {"columns": head, "rows": rows, "notes": [note]}}
        write_results(args.results, "update_cost.py", tables)
        print(f"results: {args.results}")


def measure(cfg: AgentConfig, args) -> dict[str, float]:
    """Milliseconds per update: ``project``, ``given`` (batch), ``before``, ``bare``."""
    agent, loss, updater, opt_a, opt_c, rb = _setup(cfg, args.batch)
    _, old_loss, old_updater, old_a, old_c, _ = _setup(cfg, args.batch, before=True)

    def project():
        batch = rb.sample()
        ddpg_update(loss, batch, opt_actor=opt_a, opt_critic=opt_c, grad_clip=None)
        rb.update_tensordict_priority(batch)
        updater.step()

    fixed = rb.sample()

    def given():
        ddpg_update(loss, fixed.clone(False), opt_actor=opt_a, opt_critic=opt_c, grad_clip=None)
        updater.step()

    def before():
        ddpg_update(old_loss, fixed.clone(False), opt_actor=old_a, opt_critic=old_c, grad_clip=None)
        old_updater.step()

    actor, critic = copy.deepcopy(agent.actor_net), copy.deepcopy(agent.critic_net)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    live = [p for p in (*actor.parameters(), *critic.parameters())]
    nets = {
        "actor": actor,
        "critic": critic,
        "actor_t": actor_t.train(),
        "critic_t": critic_t.train(),
        "actor_params": list(actor.parameters()),
        "critic_params": list(critic.parameters()),
        "live_params": live,
        "target_params": [*actor_t.parameters(), *critic_t.parameters()],
        "opt_a": torch.optim.Adam(actor.parameters(), lr=LR, foreach=True),
        "opt_c": torch.optim.Adam(critic.parameters(), lr=LR, foreach=True),
    }
    batch = {
        "obs": fixed["observation"],
        "act": fixed["action"],
        "rew": fixed["next", "reward"],
        "nxt": fixed["next", "observation"],
        "term": fixed["next", "terminated"],
        "w": fixed["priority_weight"].unsqueeze(-1),
    }
    return {
        "project": _timed(project, args.updates, args.repeats),
        "given": _timed(given, args.updates, args.repeats),
        "before": _timed(before, args.updates, args.repeats),
        "bare": _timed(lambda: bare_step(nets, batch), args.updates, args.repeats),
    }


if __name__ == "__main__":
    main()
