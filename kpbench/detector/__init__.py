"""The unsupervised keypoint detector: model, weights, training and evaluation.

Importing this package imports torch; the env's import path never does (the learned-kp
provider loads weights through ``kpbench.detector.weights`` only when such a task is made).
"""
