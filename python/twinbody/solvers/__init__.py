"""A run of a scene: simulate.py (the dispatcher) and simulation.py (the stepped run) over the two
paths, ida.py (MBD: constraints + IDA) and explicit.py (FE: penalties + central differences), with
what they share: constraints.py (G, the mass matrices, the saddle-point solve), assembly.py (the
initial state on the joints), dof.py (degrees of freedom), recorder.py (rows, file, Result)."""
