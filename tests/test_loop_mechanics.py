"""The training loop's mechanics observed through a real :class:`TrainingRun`: PER beta
annealing and priority updates, the learning-rate drop at the first solve, gradient
clipping and evaluating the target actor. (Resuming after the replay buffer wrapped:
``tests/test_training.py::test_resume_gives_the_same_numbers``.)"""

import pytest
import torch

from torchrl_pc.training import load_checkpoint, train
from torchrl_pc.training.config import make_config
from torchrl_pc.training.run import TrainingRun

TINY = (
    "logger.backend=none",
    "collector.total_frames=1024",
    "collector.init_random_frames=256",
    "eval.every_frames=100000",
)


def _run(make_cfg, tmp_path, *extra):
    return TrainingRun(make_config(make_cfg(*TINY, *extra)), tmp_path)


def test_per_beta_anneals_with_frames_and_priorities_follow_the_td_error(make_cfg, tmp_path):
    run = _run(
        make_cfg,
        tmp_path,
        "replay.beta=0.4",
        "replay.beta_end=1.0",
        "replay.beta_anneal_frames=512",
    )
    run.prefill()
    seen = []
    for _ in range(3):
        frames_before = run.frames
        run.collect()
        seen.append((frames_before, run.learner.replay.sampler.beta))
    for frames, beta in seen:  # set from the frames before the batch, then held at beta_end
        assert beta == pytest.approx(0.4 + min(frames / 512, 1.0) * 0.6)
    assert seen[-1][1] == pytest.approx(1.0)
    run.update(1)  # the loop's own priority write must leave sampling working
    batch = run.learner.replay.sample()
    idx = batch["index"]
    # a known td_error through the loop's public path: one transition far above the rest
    batch["td_error"] = torch.zeros(len(idx))
    batch["td_error"][0] = 1e6
    run.learner.replay.update_tensordict_priority(batch)
    hits = sum(int((run.learner.replay.sample()["index"] == idx[0]).any()) for _ in range(20))
    assert hits == 20  # sampled in (nearly) every batch once its priority dominates


def test_grad_clip_bounds_the_gradient_norm(make_cfg, tmp_path):
    run = _run(make_cfg, tmp_path, "optim.grad_clip=1e-6")
    run.prefill()
    run.collect()
    before = [p.detach().clone() for p in run.agent.critic_net.parameters()]
    run.update(1)
    for net in (run.agent.critic_net, run.agent.actor_net):
        norms = [torch.linalg.vector_norm(p.grad) for p in net.parameters() if p.grad is not None]
        assert torch.linalg.vector_norm(torch.stack(norms)).item() <= 1e-6 * (1 + 1e-4)
    # the step is still taken (Adam normalises the clipped gradient)
    assert any(
        not torch.equal(a, b)
        for a, b in zip(before, run.agent.critic_net.parameters(), strict=True)
    )


@pytest.mark.slow
def test_lr_drops_once_at_the_first_solve(make_cfg, tmp_path):
    """A real run to its first solve: afterwards both learning rates are the configured
    ones times ``optim.lr_after_solve``, once, however many evaluations follow."""
    cfg = make_config(
        make_cfg(
            "logger.backend=none", "seed=0", "optim.lr_after_solve=0.25", "eval.evals_after_solve=3"
        )
    )
    s = train(cfg, tmp_path, progress=False)
    assert s["solved"], s["last_eval"]
    ck = load_checkpoint(tmp_path)
    for opt, lr in (("opt_actor", cfg.optim.actor_lr), ("opt_critic", cfg.optim.critic_lr)):
        assert [g["lr"] for g in ck[opt]["param_groups"]] == pytest.approx([0.25 * lr])


def test_eval_policy_target_judges_the_target_actor(make_cfg, tmp_path):
    """With ``eval.policy=target`` the criterion's numbers are the target actor's: the same
    criterion run by hand on the target weights gives them, the live actor does not."""
    run = _run(make_cfg, tmp_path, "eval.policy=target", "loss.tau=0.001")
    run.prefill()
    run.collect()
    run.update(8)  # the live actor moves by lr per update, the target by tau of that
    run.evaluate()
    got = run.last_metrics["mean_iae"]
    with run.learner.loss.target_actor_network_params.to_module(run.agent.actor):
        target = run.judge.criterion.evaluate(run.agent.actor_net.action, run.plant)
    live = run.judge.criterion.evaluate(run.agent.actor_net.action, run.plant)
    assert got == pytest.approx(target["summary"]["mean_iae"], rel=1e-6)
    assert got != pytest.approx(live["summary"]["mean_iae"], rel=1e-6)
