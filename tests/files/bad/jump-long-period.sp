# [setpoints]
# format = "v15hil-setpoints"
# version = 1
# robot = "v15"
# period_s = 1.0
# joints = 3
# lines = 3
# columns = ["t", "q1", "q2", "q3"]
#
0 0.7853 -0.7853 -0.524
1 0.7853 -0.7853 -0.524
2 -2.1147 -0.7853 -0.524
