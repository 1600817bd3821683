"""The 3D viewer (viser): demos and policy rollouts as trajectories. Server side: imports
the data layer and `robot`.
"""
