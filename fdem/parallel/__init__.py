"""Distribution of one simulation over MPI ranks (docs/parallel.md)."""
