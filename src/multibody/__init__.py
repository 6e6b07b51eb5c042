"""Multi-body SE(3) equivariance for unsupervised rigid segmentation and motion estimation."""

__version__ = "0.1.0"
