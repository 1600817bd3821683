"""The studio's side of the robot agents: the registry of robots and their tokens, the
hub of connected agents, runs with their series and sim twins, and sim-to-real campaigns.

The modules are imported where they are used (the twin loads pybullet with the first run).
"""
