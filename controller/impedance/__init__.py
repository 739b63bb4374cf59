"""Model-reference impedance control of CPU_2 (impedance.md, docs/impedance.md):
the reference model, inverse kinematics, damping adaptation, the law over the
PI loop, and the experiments as lockstep scenarios."""
