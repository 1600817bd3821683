"""Settings, the database and file storage: what every part of the studio shares.
Imports nothing of ours but `app.teleop.mapping` (the stick mapping setting).
"""
