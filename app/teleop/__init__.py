"""Teleoperation: the WebSocket protocol, stick mapping, the driving session, what the
operator sees of it, and policy rollouts the operator takes over. Imports the data layer
(the recorder, the policy registry) and `robot`. The takeover experiment, which drives a
session, is in `app.experiments`.
"""
