"""Where humans work: the Gaussian-mixture workspace model, its density protocol, and the
plausibility checks of recorded human motion.
"""
