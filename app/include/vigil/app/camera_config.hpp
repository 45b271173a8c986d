#pragma once
// Camera files (config/cameras/*.toml): the camera model, the raw image size
// it was calibrated for, and the panorama to unwarp into.
//
//   [camera]          model = "catadioptric" | "equirectangular",
//                     image_width, image_height (pixels, integers)
//   [camera.mirror]   (catadioptric; required) cx, cy, r_inner, r_outer
//                     (pixels), elevation_inner_deg, elevation_outer_deg,
//                     forward_angle_deg, flip; optional radius_poly = [c0, ...]
//   [camera.equirect] (equirectangular; optional, every key optional)
//                     forward_column_frac, azimuth_increases_right,
//                     elevation_top_deg, elevation_bottom_deg
//   [panorama]        (optional, every key optional) width, height,
//                     elevation_top_deg, elevation_bottom_deg
// Field meanings: vigil/dsp/camera_model.hpp and vigil/dsp/panorama.hpp.
#include <filesystem>
#include <string>
#include <string_view>

#include "vigil/dsp/camera_model.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/panorama.hpp"

namespace vigil::app {

struct CameraConfig {
  dsp::CameraModel model;
  int image_width = 0;  // raw frames, pixels
  int image_height = 0;
  dsp::PanoramaSpec panorama;
};

bool operator==(const CameraConfig& a, const CameraConfig& b);

// Errors are one line "<source>:<line>:<column>: <what>" naming the key:
// TOML syntax errors, unknown keys or sections, missing required keys, wrong
// value types, and models or panoramas that fail validation.
Expected<CameraConfig> parseCameraConfig(std::string_view toml, std::string_view source_name);
// As parseCameraConfig; also fails when the file cannot be read.
Expected<CameraConfig> loadCameraConfig(const std::filesystem::path& path);

// A camera file that parseCameraConfig() reads back into an equal config
// (doubles are written in shortest round-trip form).
std::string formatCameraConfig(const CameraConfig& config);

}  // namespace vigil::app
