// A downstream program using the installed geoloc libraries.
#include <cmath>
#include <iostream>

#include "formats/camera/camera_models.h"
#include "formats/core/version.h"
#include "formats/geodesy/geodesy.h"

int main() {
  const geoloc::UtmCoordinate u = geoloc::UtmFromGeodetic({33.3, 44.4, 0});
  const geoloc::Camera cam = geoloc::Camera::Create(geoloc::CameraModelId::kPinhole, 1000, 640, 480);
  const auto px = cam.Project({0, 0, 1});
  const bool ok = u.zone == 38 && std::abs(u.easting_m - 444140.54) < 0.01 && px && std::abs(px->x() - 320) < 1e-9;
  std::cout << "geoloc " << geoloc::kVersionString << " consumer: UTM " << u.zone << " " << u.easting_m << " "
            << (ok ? "ok" : "WRONG") << "\n";
  return ok ? 0 : 1;
}
