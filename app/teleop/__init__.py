"""Teleoperation: the WebSocket protocol, stick mapping and the driving session."""
