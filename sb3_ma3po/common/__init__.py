"""Shared building blocks: the multi-agent VecEnv, padding, row/copy indexing."""
