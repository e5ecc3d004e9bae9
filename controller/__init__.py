"""The evolved brain: CPG, ANN, genome and fitness. Pure numpy; knows no body."""
