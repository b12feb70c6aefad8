// Real data: the 160 official building footprints of a Delft block (BGT, EPSG:28992) converted to UTM 31N and
// WGS84 by geoloc and by PROJ's cs2cs in the same run, and a map of them georeferenced by control points.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "formats/geodesy/crs.h"
#include "formats/geodesy/similarity_fit.h"

#ifndef GEOLOC_SHARED_DATA_DIR
#error "GEOLOC_SHARED_DATA_DIR must point to ../shared/data"
#endif

namespace geoloc {
namespace {

std::vector<Eigen::Vector3d> FootprintVertices() {
  const std::string path = std::string(GEOLOC_SHARED_DATA_DIR) + "/delft-ahn3-bgt/derived/bgt_pand_footprints_EPSG28992.geojson";
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << "test data missing: " << path;
  const nlohmann::json fc = nlohmann::json::parse(in);
  std::vector<Eigen::Vector3d> v;
  for (const auto& f : fc.at("features")) {
    const auto& g = f.at("geometry");
    auto add_ring = [&](const nlohmann::json& ring) {
      for (const auto& p : ring) v.emplace_back(p[0].get<double>(), p[1].get<double>(), 0.0);
    };
    if (g.at("type") == "Polygon") {
      for (const auto& ring : g.at("coordinates")) add_ring(ring);
    } else if (g.at("type") == "MultiPolygon") {
      for (const auto& poly : g.at("coordinates"))
        for (const auto& ring : poly) add_ring(ring);
    }
  }
  return v;
}

// Runs cs2cs on the points and returns its output triples (authority axis order of the target).
std::vector<Eigen::Vector3d> Cs2cs(const std::vector<Eigen::Vector3d>& pts, const std::string& from, const std::string& to) {
  const std::string in_path = ::testing::TempDir() + "/delft_points.txt";
  {
    std::ofstream out(in_path);
    out.precision(12);
    for (const Eigen::Vector3d& p : pts) out << p.x() << " " << p.y() << " " << p.z() << "\n";
  }
  const std::string cmd = "cs2cs " + from + " " + to + " -f %.10f < " + in_path;
  FILE* pipe = popen(cmd.c_str(), "r");
  EXPECT_NE(pipe, nullptr);
  std::vector<Eigen::Vector3d> out;
  char line[256];
  while (pipe && fgets(line, sizeof(line), pipe)) {
    Eigen::Vector3d p;
    if (std::sscanf(line, "%lf %lf %lf", &p.x(), &p.y(), &p.z()) == 3) out.push_back(p);
  }
  if (pipe) {
    EXPECT_EQ(pclose(pipe), 0) << cmd;
  }
  return out;
}

TEST(DelftGeorefTest, FootprintsAgreeWithCs2csToAMillimetre) {
  const std::vector<Eigen::Vector3d> rd = FootprintVertices();
  ASSERT_GT(rd.size(), 1000u);
  const CrsTransformer to_utm(Crs::Parse("EPSG:28992"), Crs::Parse("UTM:31N"));
  const CrsTransformer to_wgs(Crs::Parse("EPSG:28992"), Crs::Parse("EPSG:4326"));
  const std::vector<Eigen::Vector3d> utm_ref = Cs2cs(rd, "EPSG:28992", "EPSG:32631");
  const std::vector<Eigen::Vector3d> wgs_ref = Cs2cs(rd, "EPSG:28992", "EPSG:4326");  // lat lon order
  ASSERT_EQ(utm_ref.size(), rd.size());
  ASSERT_EQ(wgs_ref.size(), rd.size());
  double worst_m = 0, worst_deg = 0;
  for (size_t i = 0; i < rd.size(); ++i) {
    worst_m = std::max(worst_m, (to_utm.Transform(rd[i]) - utm_ref[i]).head<2>().norm());
    worst_deg = std::max(worst_deg, (to_wgs.Transform(rd[i]) - wgs_ref[i]).head<2>().cwiseAbs().maxCoeff());
  }
  std::cout << rd.size() << " footprint vertices: largest difference to cs2cs " << worst_m << " m (UTM 31N), "
            << worst_deg << " deg (WGS84)\n";
  EXPECT_LT(worst_m, 1e-3);
  EXPECT_LT(worst_deg, 1e-8);
}

TEST(DelftGeorefTest, MapOfTheFootprintsGeoreferencedToUtmByControlPoints) {
  // A "map" in a local frame: the RD coordinates shifted and turned by 25 deg, as a scanner's frame would be.
  const std::vector<Eigen::Vector3d> rd = FootprintVertices();
  const Sim3d map_from_rd(1.0, Eigen::Quaterniond(Eigen::AngleAxisd(0.436, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(-84950, -447500, 0));
  const CrsTransformer to_utm(Crs::Parse("EPSG:28992"), Crs::Parse("UTM:31N"));
  std::vector<Eigen::Vector3d> map_pts, utm_pts;
  for (size_t i = 0; i < rd.size(); i += 40) {  // about 40 control points across the block
    map_pts.push_back(map_from_rd * rd[i]);
    utm_pts.push_back(to_utm.Transform(rd[i]));
  }
  const SimilarityFitResult fit = FitSimilarityRansac(map_pts, utm_pts, {}, SimilarityFitOptions());
  ASSERT_TRUE(fit.success) << fit.reason;
  std::cout << map_pts.size() << " control points: RMS " << fit.rms_m << " m, scale " << fit.target_from_source.scale
            << " (RD New and UTM 31N scale factors differ here), " << fit.num_inliers << " inliers\n";
  EXPECT_EQ(fit.num_inliers, static_cast<int>(map_pts.size()));
  // Over a 264 x 228 m block the two conformal projections differ from a similarity by micrometres (measured:
  // 7.6e-6 m RMS); a millimetre bound leaves room for other PROJ versions.
  EXPECT_LT(fit.rms_m, 1e-3);
  EXPECT_NEAR(fit.target_from_source.scale, 1.0, 1e-3);
}

}  // namespace
}  // namespace geoloc
