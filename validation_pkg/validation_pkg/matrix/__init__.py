"""The robustness matrix: every scenario with every method, scored against stated targets."""
