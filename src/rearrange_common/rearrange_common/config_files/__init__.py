"""The schemas of the YAML files in ``config/``, one module per file (``config`` loads
them and re-exports every class)."""
