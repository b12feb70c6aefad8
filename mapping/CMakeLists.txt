# mapping/: turns raw scans and SfM reconstructions into map layers (planes, outlines, levels, segments,
# keypoints). Builds on formats/; may use PCL and CGAL. No library here yet: see docs/architecture.md.
