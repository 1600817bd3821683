"""Jobs: the queue, submitting a job, and the job configs (`config`: the contract between
the studio that queues a job and the worker that runs it). Imports `app.core`,
`app.library`, `app.models` and `robot`; never `worker`.
"""
