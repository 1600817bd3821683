"""Settings, the database and file storage: what every part of the studio shares.
The bottom of the studio: imports nothing of ours outside `app.core` (the stick mapping
setting's type is here too, `app.core.stick_mapping`).
"""
