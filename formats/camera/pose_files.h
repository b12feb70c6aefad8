#pragma once
// Text files of image poses and cameras, the inputs of `geoloc-map add-images` and the ground truth of the
// evaluation commands (spec: docs/formats/poses.md).
//
// Poses: a header line "# geoloc-poses 1.0", a line "# convention: cam_from_world" (or world_from_cam), then one
// line per image: `name qw qx qy qz tx ty tz` (quaternion w first, translation in metres, the frame named "world"
// being the map frame). Names are paths relative to the image directory, without spaces.
// Cameras: COLMAP's cameras.txt (`CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`, '#' comments).
#include <map>
#include <string>
#include <vector>

#include "formats/camera/camera_models.h"
#include "formats/geometry/rigid3.h"

namespace geoloc {

struct NamedPose {
  std::string name;
  Rigid3d cam_from_world;
  int line = 0;  // 1-based line in the source file (0 when not read from a file)
};

// Throws InputError naming file:line and field for a missing or unknown header, bad numbers, a quaternion far
// from unit norm (|q| outside [0.9, 1.1]: probably a wrong column order), duplicate names.
std::vector<NamedPose> ReadPosesFile(const std::string& path);
// Atomic write, convention cam_from_world.
void WritePosesFile(const std::string& path, const std::vector<NamedPose>& poses);

// COLMAP cameras.txt: camera id -> camera. Throws InputError naming file:line for unknown models (listing the
// known ones), wrong parameter counts, non-finite values, duplicate ids, or no camera at all.
std::map<int, Camera> ReadCamerasFile(const std::string& path);

// The poses of a COLMAP text model's images.txt (IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then one POINTS2D
// line per image, possibly empty; COLMAP's doc/format.rst): cam_from_world, named by NAME. Throws InputError naming
// file:line for a malformed pose line.
std::vector<NamedPose> ReadColmapImagesFile(const std::string& path);
void WriteCamerasFile(const std::string& path, const std::map<int, Camera>& cameras);

// Strecha's ground truth (CVPR 2008 multi-view benchmark): a directory of <image>.camera files, each three lines
// K, one line distortion (zeros), three lines R (camera -> world), one line t (the camera centre, metres), one line
// "width height"; x ~ K R^T (X - t). Named by the image ("0000.jpg.camera" -> "0000.jpg"), sorted. Throws
// InputError naming the file and value for a wrong count, a non-number, a non-rotation R, distortion, or skew.
struct StrechaCamera {
  std::string name;
  Camera camera;  // PINHOLE
  Rigid3d cam_from_world;
};
std::vector<StrechaCamera> ReadStrechaCameras(const std::string& dir);

}  // namespace geoloc
