"""Built-in hidden scenes (YAML), listed by ``erti simulate --list``.

Load them with :func:`erti.simulate.load_scene` by name (``"staircase"``, ...).
"""
