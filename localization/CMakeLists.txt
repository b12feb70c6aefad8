# localization/: computes image poses against a frozen map package. Builds on formats/ only and must never link
# PCL or CGAL (checked at configure time by geoloc_forbid_dependency in the top-level CMakeLists.txt).
# No library here yet: see docs/architecture.md.
