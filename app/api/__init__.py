"""The REST and WebSocket API: one thin route module per resource under `app/api/routes`;
what a command or the worker could need lives in the data layer, not here.
"""
