"""Drake-free perception: object segmentation, outline and exploration space E1, probe
directions and the refined cloud (paper Sec. II-B.3, II-C.1; issue 3)."""

from hardprobe.perception.directions import choose_directions, estimate_normals, valid_directions
from hardprobe.perception.outline import (
    distance_to_outline,
    exploration_space,
    median_spacing,
    object_outline,
    sampling_scale,
    signed_area,
)
from hardprobe.perception.refinement import RefinedCloud
from hardprobe.perception.segmentation import ObjectCloud, SegmentationConfig, segment_object
from hardprobe.perception.winding import points_in_outline, winding_number

__all__ = [
    "ObjectCloud",
    "RefinedCloud",
    "SegmentationConfig",
    "choose_directions",
    "distance_to_outline",
    "estimate_normals",
    "exploration_space",
    "median_spacing",
    "object_outline",
    "points_in_outline",
    "sampling_scale",
    "segment_object",
    "signed_area",
    "valid_directions",
    "winding_number",
]
