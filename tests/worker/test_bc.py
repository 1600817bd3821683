"""BC, as BC jobs and GAIL's warm start train it, prints nothing into the terminal."""

from __future__ import annotations

import warnings

import numpy as np

from robot.envs.dolly_in import DollyInEnv


def test_bc_trains_without_imitations_loss_warning(tmp_path):
    from imitation.data.types import Trajectory

    from app.jobs.learners import BCConfig
    from worker.algorithms.bc import make_bc, make_policy

    env = DollyInEnv(task="base")
    rng = np.random.default_rng(0)
    steps = 64
    demo = Trajectory(
        obs=np.stack([env.observation_space.sample() for _ in range(steps + 1)]),
        acts=rng.uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32),
        infos=None,
        terminal=True,
    )
    config = BCConfig(n_epochs=1, batch_size=32, net_arch=(8,))
    policy = make_policy(env.observation_space, env.action_space, config.net_arch, config.learning_rate)
    before = [p.detach().clone() for p in policy.parameters()]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # every warning recorded, whatever pyproject's filters say
        make_bc(policy, [demo], config, seed=0, log_dir=tmp_path / "bc").train(
            n_epochs=config.n_epochs, progress_bar=False, log_interval=10**9
        )
    assert [str(w.message) for w in caught if "requires_grad" in str(w.message)] == []
    assert any((p != b).any() for p, b in zip(policy.parameters(), before, strict=True))  # it did train
    env.close()
