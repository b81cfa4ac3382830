"""plants package of fbl."""
