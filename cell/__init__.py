"""The dual-arm cell: hardware abstraction, backends, the pick-lift routine and the CLI."""
