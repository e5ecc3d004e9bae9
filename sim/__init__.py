"""MuJoCo bodies: the T. rex variants, the rig twin, and the population evaluator."""
