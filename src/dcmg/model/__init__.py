"""The grid and its closed loop: the network (:mod:`.network`), an operating state per event
window (:mod:`.operating`, :mod:`.events`), a case (:mod:`.case`), the closed loop's equations
assembled from the components present (:mod:`.assembly`: :class:`Layout`, :class:`Model`), their
compiled kernels (:mod:`.kernels`), and the model as the integrator's system
(:mod:`.integrate`)."""

from .assembly import CONVERTER_BLOCKS, NETWORK_BLOCKS, Layout, Model
from .events import normal_operation

__all__ = ["CONVERTER_BLOCKS", "NETWORK_BLOCKS", "Layout", "Model", "normal_operation"]
