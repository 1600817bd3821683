"""The REST API: one route module per resource under `app/api/routes`."""
