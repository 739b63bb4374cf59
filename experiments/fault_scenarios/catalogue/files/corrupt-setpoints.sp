# [setpoints]
# format = "v15hil-setpoints"
# version = 1
# robot = "v15"
# period_s = 0.01
# joints = 3
# lines = 8
# columns = ["t", "q1", "q2", "q3"]
# created_by = "fault scenario corrupt-setpoint-file: line 16 lacks its joint 3 column"
#
0 0.7853 -0.7853 -0.524
0.01 0.7863 -0.7853 -0.524
0.02 0.7873 -0.7853 -0.524
0.03 0.7883 -0.7853 -0.524
0.04 0.7893 -0.7853 -0.524
0.05 0.7903 -0.7853
0.06 0.7913 -0.7853 -0.524
0.07 0.7923 -0.7853 -0.524
