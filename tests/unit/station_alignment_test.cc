#include <gtest/gtest.h>

#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "mapping/scan_mapping/station_alignment.h"
#include "tools/synth/campus.h"
#include "tools/synth/scanner.h"

namespace geoloc {
namespace {

TEST(StationAlignmentTest, GicpUndoesAKnownMisregistration) {
  synth::CampusOptions co;
  co.num_buildings = 4;
  co.pitched_roof_fraction = 0;
  const synth::SceneGeometry scene = synth::GenerateCampus(co, 17);
  const MeshRaycaster rc(scene.mesh);
  synth::ScannerOptions so;
  so.num_stations = 2;
  so.horizontal_step_deg = so.vertical_step_deg = 0.4;
  const std::vector<Eigen::Vector3d> positions = synth::ChooseStations(scene, so, 17);
  std::vector<PointCloud> stations(2);
  for (int s = 0; s < 2; ++s) {
    for (const synth::ScanPoint& p : synth::SimulateScan(rc, scene, s, positions[static_cast<size_t>(s)], so, 17).points) {
      stations[static_cast<size_t>(s)].xyz.push_back(p.position);
    }
  }
  // Misregister the second station by 15 cm and 0.3 deg about a tilted axis.
  const Rigid3d wrong(Eigen::Quaterniond(Eigen::AngleAxisd(DegToRad(0.3), Eigen::Vector3d(0.2, 0.1, 1).normalized())),
                      Eigen::Vector3d(0.12, -0.08, 0.03));
  for (Eigen::Vector3d& p : stations[1].xyz) p = wrong * p;
  StationAlignmentOptions o;
  const std::vector<StationCorrection> fixes = AlignStations(&stations, o);
  ASSERT_EQ(fixes.size(), 1u);
  ASSERT_EQ(fixes[0].reason, "ok");
  EXPECT_LT(fixes[0].rms_after_m, fixes[0].rms_before_m);
  // The correction undoes the misregistration: their composition is the identity.
  const Rigid3d residual = fixes[0].corrected_from_input * wrong;
  EXPECT_LT(RadToDeg(RotationAngleBetween(residual.rotation, Eigen::Quaterniond::Identity())), 0.03);
  // Translation at the station (the rotation's lever arm is the distance to the origin).
  EXPECT_LT((residual * positions[1] - positions[1]).norm(), 0.02);
}

TEST(StationAlignmentTest, OneStationNeedsNothingAndBadOptionsAreErrors) {
  std::vector<PointCloud> one(1);
  EXPECT_TRUE(AlignStations(&one, StationAlignmentOptions()).empty());
  StationAlignmentOptions bad;
  bad.max_correspondence_m = 0;
  EXPECT_THROW(bad.Check(), InputError);
}

}  // namespace
}  // namespace geoloc
