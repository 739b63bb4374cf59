"""The Reis V15 plant (links 1-3, harmonic drives, DC motors, PWM servo
amplifiers) as an FMI 2.0 FMU built from our own C source."""
