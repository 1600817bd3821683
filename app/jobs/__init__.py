"""Jobs: what the studio queues and a worker runs, one module per kind.

- `train`, `evaluate`, `experiment`, `improve`: each kind's config (the contract between
  the studio that queues a job and the worker that runs it, stored as JSON with the job),
  its validation and its submission, in the order a request meets them.
- `fields` (the names and bounded field types every config is written in), `learners`
  (PPO, GAIL, BC and TD3's hyperparameters), `scoring` (the evaluation and the selection):
  the parts the kinds share.
- `request` (what a job request holds), `submit` (the common step: the request checked
  against its kind, then queued) and `queue` (the queue in the database).

Imports `app.core`, `app.library`, `app.models` and `robot`; never `worker`.
"""
