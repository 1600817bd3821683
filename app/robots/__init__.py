"""The studio's side of the robot agents: the registry of robots and their tokens, the hub
of connected agents (deploys, runs with their series and sim twins), sim-to-real campaigns,
the sim-to-real report and experiment. Imports the data layer and `robot`.

The modules are imported where they are used (the twin loads pybullet with the first run).
"""
