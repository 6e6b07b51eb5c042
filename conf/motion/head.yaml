# @package _global_
# No motion estimator: the test's motions and flow are the motion head's own.
motion: null
