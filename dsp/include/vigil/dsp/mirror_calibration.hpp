#pragma once
// Mirror-ring calibration from one catadioptric image (docs/algorithms.md §1.2,
// `vigil calibrate-mirror`).
//
// Finds the centre and the outer radius of the mirror's rim and the radius of
// the dark central blob (the camera's own reflection), in pixels. The scene
// beyond the mirror may be bright (no dark surround is assumed), a support rod
// may cross the ring and the ring may run past the image border: the rim is
// fitted robustly to edge points found along radial rays (RANSAC, then an
// iteratively re-weighted geometric least-squares fit, re-casting the rays
// from each new centre).
#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

struct MirrorCalibration {
  double cx_px = 0.0;       // ring centre, image pixels (x right)
  double cy_px = 0.0;       // ring centre, image pixels (y down)
  double r_inner_px = 0.0;  // radius of the central blind spot (camera reflection)
  double r_outer_px = 0.0;  // radius of the mirror's outer rim
  // Fit quality: the fraction of rays that cross the rim inside the image and
  // found it within the final tolerance, and the RMS radial residual of those.
  double rim_support = 0.0;
  double rim_rms_px = 0.0;
};

// `image`: 8-bit grey or BGR (or BGRA), at least 64x64.
// Errors: empty/unsupported image; no circular rim found (too few rays agree
// on one circle); no dark central blob inside the rim.
Expected<MirrorCalibration> calibrateMirror(const cv::Mat& image);

}  // namespace vigil::dsp
