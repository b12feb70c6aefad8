// Real building models from ../shared/data (CityJSON 1.1 and 2.0, LoD1 and LoD2, three CRSs).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "formats/core/error.h"
#include "tools/synth/cityjson.h"
#include "tools/synth/scanner.h"

#ifndef GEOLOC_SHARED_DATA_DIR
#error "GEOLOC_SHARED_DATA_DIR must point to ../shared/data"
#endif

namespace geoloc::synth {
namespace {

std::string Data(const std::string& rel) {
  const std::string path = std::string(GEOLOC_SHARED_DATA_DIR) + "/" + rel;
  if (!std::filesystem::exists(path)) ADD_FAILURE() << "test data missing: " << path;
  return path;
}

TEST(CityJsonTest, DenHaagLod2WithSemantics) {
  const CityJsonScene s = ImportCityJson(Data("cityjson-lod2/tests/data/DH_01_subs.city.json"));
  EXPECT_EQ(s.version, "1.1");
  EXPECT_EQ(s.crs.ToString(), "EPSG:28992");  // the file names no CRS: the default
  EXPECT_EQ(s.num_wall_polygons, 48);          // SOURCE.md: 48 WallSurface, 13 RoofSurface
  EXPECT_EQ(s.num_roof_polygons, 13);
  EXPECT_EQ(s.geometry.num_buildings, 4);
  EXPECT_EQ(s.geometry.walls.size(), 48u);
  // RD New coordinates near Den Haag, shifted to a local frame.
  EXPECT_GT(s.crs_from_map_translation.x(), 50000);
  EXPECT_LT(s.geometry.building_extent.max().norm(), 200);
  for (const WallTruth& w : s.geometry.walls) {
    EXPECT_NEAR(w.normal.norm(), 1.0, 1e-9);
    EXPECT_GT(w.z_top, w.z_bottom_a);
  }
}

TEST(CityJsonTest, RotterdamCityJson2AndZurichLv95) {
  const CityJsonScene r = ImportCityJson(Data("cityjson-lod2/tests/data/rotterdam/rotterdam_subset.json"));
  EXPECT_EQ(r.version, "2.0");
  EXPECT_EQ(r.geometry.num_buildings, 16);
  EXPECT_GT(r.geometry.walls.size(), 100u);
  CityJsonOptions o;
  o.radius_m = 0;
  const CityJsonScene z = ImportCityJson(Data("cityjson-lod2/tests/data/zurich/zurich_subset_lod2.json"), o);
  EXPECT_EQ(z.crs.ToString(), "EPSG:2056");
  // SOURCE.md: 1340 WallSurface and 644 RoofSurface polygons; a few are degenerate (zero area) and skipped.
  EXPECT_GE(z.num_wall_polygons + z.skipped_degenerate, 1340 - 50) << z.BriefReport();
  EXPECT_GE(z.num_roof_polygons, 640) << z.BriefReport();
  EXPECT_LE(z.skipped_degenerate, 20) << z.BriefReport();
  o.radius_m = 200;
  const CityJsonScene near = ImportCityJson(Data("cityjson-lod2/tests/data/zurich/zurich_subset_lod2.json"), o);
  EXPECT_GT(near.skipped_far, 100);
  EXPECT_LT(near.geometry.building_extent.sizes().maxCoeff(), 450);
}

TEST(CityJsonTest, DelftLod1WithoutSemanticsIsClassifiedByNormals) {
  CityJsonOptions o;
  o.radius_m = 150;
  const CityJsonScene d = ImportCityJson(Data("delft-ahn3-bgt/cjio/delft.json"), o);
  EXPECT_EQ(d.crs.ToString(), "EPSG:7415");
  EXPECT_EQ(d.crs.horizontal_epsg(), 28992);
  EXPECT_GT(d.geometry.num_buildings, 20);
  EXPECT_GT(d.num_wall_polygons, 100);
  EXPECT_GT(d.num_roof_polygons, 20);
  // LoD1 roofs are flat.
  for (const RoofTruth& r : d.geometry.roofs) EXPECT_LT(r.z_ridge - r.z_eave, 0.3);
}

TEST(CityJsonTest, RealBuildingsGiveRealScans) {
  const CityJsonScene s = ImportCityJson(Data("cityjson-lod2/tests/data/DH_01_subs.city.json"));
  const MeshRaycaster rc(s.geometry.mesh);
  ScannerOptions o;
  o.num_stations = 2;
  o.horizontal_step_deg = o.vertical_step_deg = 0.5;
  size_t walls = 0;
  const auto stations = ChooseStations(s.geometry, o, 3);
  for (size_t i = 0; i < stations.size(); ++i) {
    for (const ScanPoint& p : SimulateScan(rc, s.geometry, static_cast<int>(i), stations[i], o, 3).points) {
      walls += p.kind == SurfaceKind::kWall;
    }
  }
  EXPECT_GT(walls, 2000u);
}

void WriteFile(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

TEST(CityJsonTest, MalformedFilesAreInputErrors) {
  const std::string dir = ::testing::TempDir();
  auto error_of = [&](const std::string& text) {
    WriteFile(dir + "/bad.city.json", text);
    try {
      ImportCityJson(dir + "/bad.city.json");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error_of("{\"type\": \"FeatureCollection\"}").find("expected \"CityJSON\""), std::string::npos);
  EXPECT_NE(error_of("{\"type\": \"CityJSON\", \"version\": \"3.0\"}").find("1.x or 2.x"), std::string::npos);
  EXPECT_NE(error_of("{\"type\": \"CityJSON\", \"version\": \"1.1\", \"vertices\": [], \"CityObjects\": {}}").find("requires a transform"), std::string::npos);
  const std::string head = "{\"type\":\"CityJSON\",\"version\":\"2.0\",\"transform\":{\"scale\":[0.001,0.001,0.001],\"translate\":[0,0,0]},";
  EXPECT_NE(error_of(head + "\"vertices\":[[0,0,0]],\"CityObjects\":{\"b\":{\"type\":\"Building\",\"geometry\":[{\"type\":\"MultiSurface\",\"lod\":\"2\",\"boundaries\":[[[0,1,2]]]}]}}}").find("vertex index out of range"), std::string::npos);
  EXPECT_NE(error_of(head + "\"vertices\":[],\"CityObjects\":{}}").find("no Building"), std::string::npos);
  EXPECT_NE(error_of("{not json").find("not valid JSON"), std::string::npos);
}

}  // namespace
}  // namespace geoloc::synth
