"""A run of a scene: simulate.py (the dispatcher) and simulation.py (the stepped run) over the two
paths, ida.py (MBD: constraints + IDA; its checks in ida_checks.py) and explicit.py (FE: penalties
+ central differences; its checks in explicit_checks.py), with what they share: constraints.py (G,
the mass matrices, the saddle-point solve), assembly.py (the initial state on the joints), dof.py
(degrees of freedom), recorder.py (rows, file, Result, and the run loop: run, finish)."""
