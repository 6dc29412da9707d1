"""A3C2: Asynchronous Advantage Actor-Critic with Communication."""

__version__ = "0.1.0"
