"""The ``fsf-opt`` command line: one module per command, on top of every other layer
(docs/architecture.md)."""
