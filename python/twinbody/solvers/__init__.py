"""A run of a scene: simulate.py (the dispatcher) and simulation.py (the stepped run) over the two
paths, ida.py (MBD: constraints + IDA) and explicit.py (FE: penalties + central differences), with
what both use: assembly.py (the initial state on the joints), dof.py, recorder.py (rows, file, Result)."""
