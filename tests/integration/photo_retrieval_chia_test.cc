// Real data: retrieval of overlapping photos (PhotoRetrieval, the registration pass's candidates without GPS) on the
// 11 real DJI FC3170 photos of ../shared/data/chia-nadir-drone (4000 x 2250, 52-119 m over a town with 10-14 storey
// towers). The reference is independent of the photos' pixels: each photo's ground footprint from its own EXIF GPS
// fix, RelativeAltitude and gimbal yaw (nadir, flat ground, the FC3170's 24 mm equivalent focal length), and the
// share of a query's footprint that another photo's covers. Retrieval sees descriptors only.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "formats/features/features.h"
#include "formats/geometry/angles.h"
#include "formats/geometry/polygon2.h"
#include "formats/text/csv.h"
#include "localization/overhead/photo_retrieval.h"
#include "tests/integration/shared_data.h"

namespace geoloc {
namespace {

const std::string kDir = SharedDataset("chia-nadir-drone");

struct Footprint {
  std::string name;
  std::vector<Eigen::Vector2d> ring;  // east, north metres from the first photo
};

// The share of `a`'s footprint that `b` covers (a 40 x 40 grid over a).
double CoveredShare(const Footprint& a, const Footprint& b) {
  const Eigen::Vector2d o = a.ring[0], u = a.ring[1] - a.ring[0], v = a.ring[3] - a.ring[0];
  int in = 0, n = 0;
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 40; ++j, ++n) in += PointInPolygon(b.ring, o + (i + 0.5) / 40 * u + (j + 0.5) / 40 * v) ? 1 : 0;
  }
  return static_cast<double>(in) / n;
}

TEST(PhotoRetrievalChia, TheBestRankedPhotosOverlapTheQuery) {
  const CsvTable table = ReadCsvFile(kDir + "/exif_all_present_images.csv");
  const int c_name = table.RequireColumn({"FileName"}), c_lat = table.RequireColumn({"GPSLatitude"}), c_lon = table.RequireColumn({"GPSLongitude"});
  const int c_alt = table.RequireColumn({"RelativeAltitude"}), c_yaw = table.RequireColumn({"GimbalYawDegree"});
  std::map<std::string, size_t> row_of;
  for (size_t r = 0; r < table.rows.size(); ++r) row_of[table.rows[r][static_cast<size_t>(c_name)]] = r;
  const std::vector<std::string> names = {"DJI_0016.JPG", "DJI_0018.JPG", "DJI_0020.JPG", "DJI_0046.JPG", "DJI_0048.JPG", "DJI_0050.JPG",
                                          "DJI_0110.JPG", "DJI_0114.JPG", "DJI_0118.JPG", "DJI_0122.JPG", "DJI_0190.JPG"};
  // 24 mm equivalent over the 43.3 mm diagonal, a 16:9 frame: half-width 0.786, half-height 0.442 of the altitude.
  const double half_w = 21.63 * 16 / std::hypot(16.0, 9.0) / 24, half_h = 21.63 * 9 / std::hypot(16.0, 9.0) / 24;
  std::vector<Footprint> footprints;
  double lat0 = 0, lon0 = 0;
  for (const std::string& n : names) {
    ASSERT_TRUE(row_of.count(n)) << n;
    const size_t r = row_of[n];
    const double lat = table.GetDouble(r, c_lat), lon = table.GetDouble(r, c_lon), alt = table.GetDouble(r, c_alt), yaw = DegToRad(table.GetDouble(r, c_yaw));
    if (footprints.empty()) lat0 = lat, lon0 = lon;
    const Eigen::Vector2d c((lon - lon0) * 111320.0 * std::cos(DegToRad(lat0)), (lat - lat0) * 110540.0);
    const Eigen::Vector2d up(std::sin(yaw), std::cos(yaw)), right(std::cos(yaw), -std::sin(yaw));  // the image's top and right on the ground
    const Eigen::Vector2d w = right * half_w * alt, h = up * half_h * alt;
    footprints.push_back({n, {c - w - h, c + w - h, c + w + h, c - w + h}});
  }
  FeatureOptions fo;  // as the registration pass extracts them
  fo.first_octave = 0;
  fo.max_features = 6000;
  std::vector<ImageFeatures> features;
  for (const std::string& n : names) features.push_back(ExtractFeaturesFromFile(kDir + "/images/" + n, fo));
  std::vector<const ImageFeatures*> photos;
  for (const ImageFeatures& f : features) photos.push_back(&f);
  const PhotoRetrieval retrieval(photos, PhotoRetrievalOptions());
  int queries = 0, best_overlapping = 0;
  for (size_t q = 0; q < names.size(); ++q) {
    std::vector<double> share(names.size(), 0.0);
    double best_share = 0;
    for (size_t i = 0; i < names.size(); ++i) {
      if (i != q) share[i] = CoveredShare(footprints[q], footprints[i]);
      best_share = std::max(best_share, share[i]);
    }
    const std::vector<RetrievedPhoto> ranked = retrieval.Rank(features[q], static_cast<int>(q));
    std::string line = names[q] + ":";
    for (const RetrievedPhoto& r : ranked) line += " " + names[static_cast<size_t>(r.index)].substr(4, 4) + " (" + std::to_string(r.votes) + " votes, " +
                                                  std::to_string(static_cast<int>(100 * share[static_cast<size_t>(r.index)])) + " %)";
    std::printf("%s\n", line.c_str());
    for (const RetrievedPhoto& r : ranked) EXPECT_NE(r.index, static_cast<int>(q));
    if (best_share < 0.3) continue;  // no photo covers a third of this one
    ++queries;
    ASSERT_FALSE(ranked.empty()) << line;
    // The best-ranked photo covers a fair share of the query (measured: 47-100 %), the second too where there is one
    // (a photo of another run far away never comes first: with votes for the nearest descriptor's photo alone every
    // photo got 300-570 votes and 0122's best covered 4 % of it).
    if (share[static_cast<size_t>(ranked[0].index)] >= 0.25) ++best_overlapping;
    if (ranked.size() >= 2) {
      EXPECT_GE(share[static_cast<size_t>(ranked[1].index)], 0.1) << line;
    }
  }
  EXPECT_GE(queries, 10);
  EXPECT_EQ(best_overlapping, queries);
}

}  // namespace
}  // namespace geoloc
