"""Multi-body SE(3) equivariance for unsupervised rigid segmentation and motion estimation."""

__version__ = "0.1.0"
def load(*args, **kwargs): return __import__("multibody.api").api.load(*args, **kwargs)  # noqa: E701, E704
