# The inputs a stage used for one output in timed execution (ftc_common/stage_node.py): the
# header stamp of the message it took for each input, so that offline reprocessing
# (scripts/ftc reprocess) feeds the same messages again. Not published in lockstep, where
# every input of an output carries that output's stamp (previous inputs: one period before).
std_msgs/Header header              # stamp: the stamp of the outputs (the tick); frame_id: ""
string node                         # the stage's node name
string[] keys                       # the stage spec's input keys used, in the spec's order
builtin_interfaces/Time[] stamps    # header stamp of the message used for each key
