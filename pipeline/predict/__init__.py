"""``rigtwin predict``: what the rig will measure under conditions it has not run, on the
identified twin, with 95 % prediction intervals."""
