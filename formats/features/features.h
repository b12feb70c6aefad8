#pragma once
// Local image features shared by the mapping tools (keypoints of prior images) and the localizers (keypoints of
// query images): SIFT (Lowe 2004) through OpenCV's features2d, with the contrast normalization of seed 001
// (global histogram equalization) or CLAHE as options. Both sides of the toolkit must describe images the same
// way, so this is the one place that does it.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace geoloc {

struct FeatureOptions {
  int max_features = 8000;              // keep the strongest (by detector response); 0 = all
  std::string equalization = "none";    // "none", "global" (cv::equalizeHist, seed 001 sec. 2.2) or "clahe"
  double clahe_clip_limit = 2.0;        // CLAHE contrast limit
  int clahe_tile_grid = 8;              // CLAHE tiles per image side
  int octave_layers = 3;                // SIFT layers per octave
  double contrast_threshold = 0.02;     // SIFT DoG contrast threshold (OpenCV default 0.04; lower = more features)
  double edge_threshold = 10;           // SIFT edge response threshold
  double sigma = 1.6;                   // SIFT base blur, px
  // First octave of the SIFT scale space (COLMAP's SiftExtraction.first_octave): -1 doubles the image first (finer
  // keypoints, ~3-4x the time; OpenCV's and COLMAP's default), 0 starts at the native resolution. OpenCV 4.6 always
  // doubles, so 0 detects on the image halved (area average) and doubled back by OpenCV: the native grid, without
  // the frequencies above half its Nyquist (the 1.6 px base blur keeps 4 % of them there anyway).
  int first_octave = -1;
  int max_image_pixels = 200'000'000;   // larger images are refused (memory), px
  // Throws InputError naming the bad field.
  void Check() const;
};

struct ImageFeatures {
  int width = 0, height = 0;               // px
  std::vector<Eigen::Vector4f> keypoints;  // x px, y px (centre of the top-left pixel = 0.5), scale px, orientation rad
  std::vector<std::uint8_t> descriptors;   // row-major, keypoints.size() x 128, SIFT-128-uint8
  size_t size() const { return keypoints.size(); }
};

// True for the file extensions geoloc reads as images (.jpg .jpeg .png .tif .tiff .bmp .pgm .ppm, any case).
bool HasImageExtension(const std::string& path);

// Reads an image file (any format OpenCV reads; colour is converted to grey) and extracts its SIFT features.
// Throws InputError naming the file when it cannot be read, is empty, smaller than 16x16 or larger than
// options.max_image_pixels.
ImageFeatures ExtractFeaturesFromFile(const std::string& path, const FeatureOptions& options);

// An 8-bit grey image, row-major.
struct GreyImage {
  int width = 0, height = 0;                 // of the decoded image, px
  int full_width = 0, full_height = 0;       // of the file (= width x reduction, up to rounding)
  int reduction = 1;
  std::vector<std::uint8_t> pixels;
};

// Reads an image file as grey with the checks every reader of images needs: missing, empty or truncated files
// (a JPEG without its end-of-image marker), undecodable data, more than `max_image_pixels` pixels, less than
// 16x16 pixels: InputError naming the file. `reduction` 1, 2, 4 or 8 decodes at that fraction of the size (JPEG:
// by DCT scaling, faster than decoding whole).
GreyImage ReadGreyImage(const std::string& path, double max_image_pixels, int reduction = 1);

// Extracts SIFT features of an 8-bit grey image given as a row-major buffer (width x height bytes).
ImageFeatures ExtractFeatures(const std::uint8_t* grey, int width, int height, const FeatureOptions& options,
                              const std::string& source = "image");

}  // namespace geoloc
