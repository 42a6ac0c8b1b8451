"""Design tools built on :mod:`swashlab.models`: metrics, controllers, optimisers, CLI."""
