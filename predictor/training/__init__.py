"""Training the stage 2 network: settings, the loop, checkpoints, cached scorer weights, run bookkeeping."""
