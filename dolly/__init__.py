"""The `dolly` command, assembled from the commands each part owns (`robot.cli`,
`worker.cli`, `app.cli`). Imports those parts; nothing imports it.
"""
