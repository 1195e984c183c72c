"""The lockstep runner: the whole loop over the real CAN path in simulated time, its scenarios."""
