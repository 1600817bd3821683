"""Teleoperation: the WebSocket protocol, stick mapping and the driving session. Imports the
data layer (the recorder) and `robot`.
"""
