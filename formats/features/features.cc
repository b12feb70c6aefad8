#include "formats/features/features.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "formats/core/error.h"

namespace geoloc {

void FeatureOptions::Check() const {
  ErrorCollector errors("feature options");
  if (max_features < 0) errors.Add("max_features", std::to_string(max_features), "expected >= 0 (0 = all)");
  if (equalization != "none" && equalization != "global" && equalization != "clahe") {
    errors.Add("equalization", equalization, "expected none, global or clahe");
  }
  if (!(clahe_clip_limit > 0)) errors.Add("clahe_clip_limit", FormatValue(clahe_clip_limit), "expected > 0");
  if (clahe_tile_grid < 1) errors.Add("clahe_tile_grid", std::to_string(clahe_tile_grid), "expected >= 1");
  if (octave_layers < 1) errors.Add("octave_layers", std::to_string(octave_layers), "expected >= 1");
  if (first_octave != -1 && first_octave != 0) errors.Add("first_octave", std::to_string(first_octave), "expected -1 (image doubled) or 0 (native resolution)");
  if (!(contrast_threshold > 0)) errors.Add("contrast_threshold", FormatValue(contrast_threshold), "expected > 0");
  if (!(edge_threshold > 0)) errors.Add("edge_threshold", FormatValue(edge_threshold), "expected > 0");
  if (!(sigma > 0)) errors.Add("sigma", FormatValue(sigma), "expected > 0 px");
  if (max_image_pixels < 256) errors.Add("max_image_pixels", std::to_string(max_image_pixels), "expected >= 256");
  errors.ThrowIfAny();
}

namespace {

ImageFeatures Extract(const cv::Mat& grey_in, const FeatureOptions& options) {
  cv::Mat grey = grey_in;
  if (options.equalization == "global") {
    cv::equalizeHist(grey_in, grey);
  } else if (options.equalization == "clahe") {
    cv::Ptr<cv::CLAHE> clahe =
        cv::createCLAHE(options.clahe_clip_limit, cv::Size(options.clahe_tile_grid, options.clahe_tile_grid));
    clahe->apply(grey_in, grey);
  }
  cv::Ptr<cv::SIFT> sift = cv::SIFT::create(0, options.octave_layers, options.contrast_threshold,
                                            options.edge_threshold, options.sigma, CV_8U);
  // Detection and descriptors in one pass over one scale space (detect() then compute() builds it twice).
  std::vector<cv::KeyPoint> all;
  cv::Mat all_desc;
  if (options.first_octave == 0 && grey.cols >= 32 && grey.rows >= 32) {
    cv::Mat half;
    cv::resize(grey, half, cv::Size(grey.cols / 2, grey.rows / 2), 0, 0, cv::INTER_AREA);
    sift->detectAndCompute(half, cv::noArray(), all, all_desc);
    // Back to the full image (OpenCV's pixel centres at integer coordinates): half-image pixel i covers full pixels
    // 2i and 2i + 1, centre 2i + 0.5.
    const float sx = static_cast<float>(grey.cols) / static_cast<float>(half.cols), sy = static_cast<float>(grey.rows) / static_cast<float>(half.rows);
    for (cv::KeyPoint& k : all) {
      k.pt = cv::Point2f((k.pt.x + 0.5f) * sx - 0.5f, (k.pt.y + 0.5f) * sy - 0.5f);
      k.size *= 0.5f * (sx + sy);
    }
  } else {
    sift->detectAndCompute(grey, cv::noArray(), all, all_desc);
  }
  GEOLOC_CHECK(all.empty() || (all_desc.type() == CV_8U && all_desc.cols == 128 && all_desc.rows == static_cast<int>(all.size())),
               "unexpected SIFT descriptor layout");
  // OpenCV detects in parallel and returns keypoints in thread order: sort them into a total order (strongest
  // first, then position, size and angle) so that the same image always gives the same features.
  std::vector<size_t> order(all.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t ia, size_t ib) {
    const cv::KeyPoint& a = all[ia];
    const cv::KeyPoint& b = all[ib];
    if (a.response != b.response) return a.response > b.response;
    if (a.pt.y != b.pt.y) return a.pt.y < b.pt.y;
    if (a.pt.x != b.pt.x) return a.pt.x < b.pt.x;
    if (a.size != b.size) return a.size < b.size;
    if (a.angle != b.angle) return a.angle < b.angle;
    return ia < ib;
  });
  if (options.max_features > 0 && order.size() > static_cast<size_t>(options.max_features)) {
    order.resize(static_cast<size_t>(options.max_features));
  }
  std::vector<cv::KeyPoint> kps;
  kps.reserve(order.size());
  cv::Mat desc(static_cast<int>(order.size()), 128, CV_8U);
  for (size_t i = 0; i < order.size(); ++i) {
    kps.push_back(all[order[i]]);
    all_desc.row(static_cast<int>(order[i])).copyTo(desc.row(static_cast<int>(i)));
  }
  ImageFeatures f;
  f.width = grey.cols;
  f.height = grey.rows;
  f.keypoints.reserve(kps.size());
  f.descriptors.resize(kps.size() * 128);
  constexpr double kPi = 3.14159265358979323846;
  for (size_t i = 0; i < kps.size(); ++i) {
    const cv::KeyPoint& k = kps[i];
    // OpenCV puts pixel centres at integer coordinates; geoloc (as COLMAP) at +0.5.
    f.keypoints.emplace_back(k.pt.x + 0.5f, k.pt.y + 0.5f, k.size / 2.0f,
                             static_cast<float>(k.angle < 0 ? 0.0 : k.angle * kPi / 180.0));
    std::copy_n(desc.ptr<std::uint8_t>(static_cast<int>(i)), 128, f.descriptors.data() + 128 * i);
  }
  return f;
}

}  // namespace

ImageFeatures ExtractFeatures(const std::uint8_t* grey, int width, int height, const FeatureOptions& options,
                              const std::string& source) {
  options.Check();
  if (width < 16 || height < 16) {
    throw InputError(source, "size", std::to_string(width) + "x" + std::to_string(height),
                     "expected an image of at least 16x16 pixels");
  }
  const cv::Mat m(height, width, CV_8U, const_cast<std::uint8_t*>(grey));
  return Extract(m, options);
}

bool HasImageExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".tif" || ext == ".tiff" || ext == ".bmp" ||
         ext == ".pgm" || ext == ".ppm";
}

GreyImage ReadGreyImage(const std::string& path, double max_image_pixels, int reduction) {
  if (reduction != 1 && reduction != 2 && reduction != 4 && reduction != 8) {
    throw InputError(path, "reduction", std::to_string(reduction), "expected 1, 2, 4 or 8");
  }
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path, "file", "missing", "expected an image file");
  }
  if (std::filesystem::file_size(path, ec) == 0) throw InputError(path, "file", "0 bytes", "expected an image file");
  // libjpeg decodes a truncated JPEG with a warning and fills the rest with grey: refuse it instead.
  {
    std::ifstream in(path, std::ios::binary);
    unsigned char head[2] = {0, 0};
    in.read(reinterpret_cast<char*>(head), 2);
    if (head[0] == 0xFF && head[1] == 0xD8) {
      in.seekg(0, std::ios::end);
      const std::streamoff size = in.tellg();
      const std::streamoff tail_len = std::min<std::streamoff>(size, 64);
      std::string tail(static_cast<size_t>(tail_len), '\0');
      in.seekg(size - tail_len);
      in.read(tail.data(), tail_len);
      if (tail.find("\xFF\xD9") == std::string::npos) {
        throw InputError(path, "JPEG", "no end-of-image marker at byte " + std::to_string(size),
                         "the file is truncated (an interrupted copy?)");
      }
    }
  }
  // Refuse absurd sizes before decoding (cv::imread has its own 2^30 pixel cap, but memory runs out earlier).
  // (OpenCV asserts on images smaller than the reduction: then the file is small and read whole below.)
  cv::Mat reduced;
  bool reduced_failed = false;
  try {
    reduced = cv::imread(path, cv::IMREAD_REDUCED_GRAYSCALE_8);
  } catch (const cv::Exception&) {
    reduced_failed = true;
  }
  if (!reduced_failed && reduced.empty()) throw InputError(path, "image", "unreadable or truncated", "expected an image OpenCV decodes");
  if (static_cast<double>(reduced.cols) * reduced.rows * 64.0 > max_image_pixels) {
    throw InputError(path, "size", "about " + std::to_string(reduced.cols * 8) + "x" + std::to_string(reduced.rows * 8),
                     "larger than max_image_pixels = " + std::to_string(max_image_pixels));
  }
  cv::Mat grey;
  int used_reduction = reduction;
  const int flags[] = {cv::IMREAD_GRAYSCALE, cv::IMREAD_REDUCED_GRAYSCALE_2, cv::IMREAD_REDUCED_GRAYSCALE_4, cv::IMREAD_REDUCED_GRAYSCALE_8};
  const int flag_index = reduction == 1 ? 0 : reduction == 2 ? 1 : reduction == 4 ? 2 : 3;
  try {
    grey = cv::imread(path, flags[flag_index]);
  } catch (const cv::Exception& e) {
    if (reduction == 1) throw InputError(path, "image", "undecodable", std::string("OpenCV cannot decode it: ") + e.what());
  }
  if (grey.empty() && reduction != 1) {  // too small to reduce: read whole
    used_reduction = 1;
    try {
      grey = cv::imread(path, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception& e) {
      throw InputError(path, "image", "undecodable", std::string("OpenCV cannot decode it: ") + e.what());
    }
  }
  if (grey.empty()) throw InputError(path, "image", "unreadable or truncated", "expected an image OpenCV decodes");
  if (grey.cols * used_reduction < 16 || grey.rows * used_reduction < 16) {
    throw InputError(path, "size", std::to_string(grey.cols * used_reduction) + "x" + std::to_string(grey.rows * used_reduction),
                     "expected an image of at least 16x16 pixels");
  }
  GreyImage out;
  out.width = grey.cols;
  out.height = grey.rows;
  out.reduction = used_reduction;
  out.full_width = grey.cols * used_reduction;
  out.full_height = grey.rows * used_reduction;
  // (A reduced decode gives ceil(size / reduction): full_width/height can exceed the file's by < reduction.)
  out.pixels.assign(grey.data, grey.data + static_cast<size_t>(grey.cols) * static_cast<size_t>(grey.rows));
  if (!grey.isContinuous()) {
    for (int y = 0; y < grey.rows; ++y) std::copy(grey.ptr<std::uint8_t>(y), grey.ptr<std::uint8_t>(y) + grey.cols, out.pixels.begin() + static_cast<long>(y) * grey.cols);
  }
  return out;
}

ImageFeatures ExtractFeaturesFromFile(const std::string& path, const FeatureOptions& options) {
  options.Check();
  GreyImage g = ReadGreyImage(path, options.max_image_pixels, 1);
  cv::Mat grey(g.height, g.width, CV_8U, g.pixels.data());
  return Extract(grey, options);
}

}  // namespace geoloc
