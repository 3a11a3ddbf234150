"""Both paths side by side: compare.py + profiles.py (the comparison of one scene) with
comparison_report.py (its tables and figures), bench.py (speed against error), report.py (figures,
HTML); the built-in sweep files (`twinbody sweep NAME`)."""
