"""Generic polytopes and robust control invariant sets: matrices in, sets out."""
