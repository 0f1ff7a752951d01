"""Multi-seed experiments (Ray) and their figures: the thesis' Chapter 5, reproducible."""
