"""sweeps package of fbl."""
