"""Learning: the job runner, GAIL / PPO / BC / TD3, evaluation, ONNX export, experiments and
their commands. Imports `robot` and the studio's data layer, never its server.
"""
