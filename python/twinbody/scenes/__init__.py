"""The scene: the model users build and read (scene.py: bodies, joints, forces, TOML, validation,
the registry of built-in scenes), the scenes built in code (builders.py) and the built-in scene
files (*.toml)."""
