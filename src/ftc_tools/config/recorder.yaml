# Bag recorder defaults (ftc_tools/recorder.py).
recorder:
  ros__parameters:
    output: ""                 # bag directory to create (scripts/ftc run sets DIR/bag)
    idle_after_done_s: 0.3     # wall s of silence after /vehicle_sim/done before the bag closes
