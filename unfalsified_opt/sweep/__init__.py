"""Parameter sweeps and Monte Carlo: any scenario over many configurations, on Dask.

    from unfalsified_opt.sweep import Sweep
    table = Sweep("spacecraft", out="runs/mc", draws=200, seed=0,
                  overrides=["monte_carlo.draws=0", 'run.channels=["elevation"]'],
                  metrics=["channels.elevation.final_meets_spec_on_true_plant"]).run(workers=2)

``spec`` says what the tasks are (axes, draws, seeds), ``records`` how they are kept on disk
(atomic per-task records, resumable), ``core`` runs them through ``cluster.run_tasks`` (this
process, a LocalCluster or an existing scheduler), ``outputs``/``figures`` rebuild the table, the
statistics and the figures from the records. docs/sweeps.md has the whole story.
"""

from .core import Sweep, SweepOutcome, run_task
from .spec import DISTRIBUTIONS

__all__ = ["DISTRIBUTIONS", "Sweep", "SweepOutcome", "run_task"]
