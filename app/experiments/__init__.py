"""The studio's experiments: the code of the `dolly experiment` commands that drive the
whole studio the way a person would, and write their reports (docs/results.md).

- `takeover` (`dolly experiment takeover`): learning from corrections, round by round,
  with `scripted_operator` (the scripted expert as the filmmaker at the pad) taking over
  rollouts in the teleop session; `takeover_report` sums its seeds up and writes its report.
- `sim2real` (`dolly experiment sim2real`): sim-to-real campaigns of several policies on
  the twin, through the served studio, side by side.

Imports the studio's rooms (the teleop session, the jobs, the served API); nothing in the
studio imports this room but `app.cli`.
"""
