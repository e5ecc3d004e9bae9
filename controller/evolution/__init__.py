"""Optimisers over bounded real vectors (REX GA, CMA-ES); they know nothing of physics."""
