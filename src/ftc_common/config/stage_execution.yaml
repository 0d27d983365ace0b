# How every stage node runs (ftc_common/stage_spec.py StageExecution, ftc_common/stage_node.py).
# scripts/ftc run sets these per run in each stage's parameter file: lockstep for simulated
# lockstep runs, timed for --realtime and --no-sim (--execution chooses).
stage_execution:
  ros__parameters:
    execution: lockstep       # lockstep (inputs of one stamp) | timed (own period, newest inputs)
    timed_period_s: 0.01      # [s] timed: period of the stage's ticks (node time; the run's control period)
    max_input_age_s: 0.05     # [s] timed: an input older than this at a tick is refused (hold + ERROR)
