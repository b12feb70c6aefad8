#pragma once
// Rotation between two sets of line segments in the Hough domain (Censi, Iocchi, Grisetti, "Scan matching in the
// Hough domain", ICRA 2005): the Hough spectrum HS(theta) = sum_rho HT(theta, rho)^2 does not change when the
// segments are translated, and turns into a circular shift along theta when they are rotated; the rotation is
// where the circular cross-correlation of the two spectra peaks. The spectrum has period pi, so every peak stands
// for two rotations (alpha and alpha + pi); rectangular layouts add peaks 90 deg apart. All of them are returned as
// hypotheses, for a translation search to decide.
#include <vector>

#include "localization/overhead/fdcm.h"

namespace geoloc {

struct HoughSpectrumOptions {
  int num_angles = 360;     // bins of theta over [0, pi)
  double rho_step_px = 1;   // bin size along rho
  void Check() const;
};

// The Hough spectrum of segments: each segment adds its length, spread uniformly over the rho interval it projects
// onto, to HT(theta, .) for every theta; HS(theta) = sum over rho of HT^2. Zero-mean, unit-norm (all zeros when
// there are no segments).
std::vector<double> HoughSpectrum(const std::vector<Segment2d>& segments, const HoughSpectrumOptions& options);

struct RotationPeak {
  double angle_rad = 0;  // rotation of the target relative to the template, in [0, pi), image axes
  double score = 0;      // normalized cross-correlation at the peak, in [-1, 1]
};

// Local maxima of the circular cross-correlation of two spectra of the same size, best first, refined to a
// fraction of a bin by a parabola; peaks below `min_relative` x the best are dropped; at most `max_peaks`.
std::vector<RotationPeak> SpectrumRotationPeaks(const std::vector<double>& template_spectrum,
                                                const std::vector<double>& target_spectrum, int max_peaks,
                                                double min_relative);

}  // namespace geoloc
