# @package _global_
# The segmentation metrics score the network's slots as they are.
postprocess: null
