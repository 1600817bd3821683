"""Learning: the job runner, GAIL / PPO / BC / TD3, evaluation, ONNX export, experiments."""
