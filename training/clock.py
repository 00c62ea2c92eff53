"""Training time that survives a resume (light_train.py, layers_train.py,
intrinsic_train.py, train.py).

A call's `--minutes` is the whole run's budget of active time, kept in the
run's checkpoint: a call that resumes the same checkpoint folder after an
interruption (a session that ended, a killed job) trains on to that total,
with the learning-rate schedule where it was, and a call on a finished run
trains nothing, so `training/run.sh STEP` can be rerun safely. A checkpoint
copied from another folder (run.sh train-light's second phase) or one
written before this clock starts a run of its own. A step counts at most
30 s, so a paused process or a stalled machine does not use up the budget.
"""

from __future__ import annotations

import os
import time


class Clock:
    def __init__(self, ckpt_dir, minutes, state=None):
        self.run = os.path.abspath(ckpt_dir)
        self.budget = float(minutes) * 60
        mine = isinstance(state, dict) and state.get("run") == self.run
        self.active = float(state["active"]) if mine else 0.0
        self._t = time.time()

    def running(self):
        return self.active < self.budget

    def frac(self):
        """How far through the budget the run is, 0..1 (the schedule's position)."""
        return min(self.active / self.budget, 1.0) if self.budget > 0 else 1.0

    def tick(self):
        """Counts the time since the last tick (a training step), at most 30 s."""
        now = time.time()
        self.active += min(now - self._t, 30.0)
        self._t = now

    def state(self):
        """What the checkpoint keeps (`Clock(ckpt_dir, minutes, state)` resumes it)."""
        return {"run": self.run, "active": self.active, "budget": self.budget}

    def report(self):
        return f"{self.active / 60:.1f} of {self.budget / 60:.1f} active minutes"
