"""The genetic algorithm: DEAP operators and the ask/tell optimizer."""
