"""Robot model of the paper's Fig. 2 and the joint/cell conventions."""
