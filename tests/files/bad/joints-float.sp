# [setpoints]
# format = "v15hil-setpoints"
# version = 1
# robot = "v15"
# period_s = 0.01
# joints = 3.0
# lines = 2
# columns = ["t", "q1", "q2", "q3"]
#
0 0.7853 -0.7853 -0.524
0.01 0.7853 -0.7853 -0.524
