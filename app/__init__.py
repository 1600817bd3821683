"""The studio: its data layer (`core`, `library`, `jobs`, `models`, `studio`) and its server
(`api`, `robots`, `teleop`, `viewer`, `security`, `launcher`). Imports `robot`, never `worker`.
"""
