"""Built-in sweep files (studies): `twinbody sweep NAME`."""
