"""fmpy scripts for the hyq_vfa FMU (closed loop against MuJoCo HyQ)."""
