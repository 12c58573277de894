"""The NumPy float64 reference renderer of the same contract as the
kernels, and its own acceleration grid."""
