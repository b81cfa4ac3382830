"""trajectories package of fbl."""
