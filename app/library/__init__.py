"""What the studio keeps: demos and their files, takes being recorded, datasets, imports
and exports, quality and outliers, sample demos, trained policies. Imports `app.core`,
`app.models` and `robot` only: the server and the worker both build on it.
"""
