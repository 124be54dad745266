"""fracsync's version, in one place: the package's ``__version__`` and the build's (hatch reads
this file), and what run caches, sweep records and checkpoints are stamped with."""

__version__ = "0.1.0"
