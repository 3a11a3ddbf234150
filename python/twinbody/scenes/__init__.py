"""The scene: the model users build and read (scene.py, with the element types of elements.py),
read from its TOML layout (reading.py) and validated (validation.py), written back (toml.py),
loaded by name or path (registry.py); scenes built in code (builders.py) and the built-in scene
files (*.toml)."""
