"""Adapters: evaluators, executors, the DEAP bridge and stoppers for other optimizers (installed as ``tao_opt.adapters``)."""
