#pragma once
// The anomaly-detection file (config/anomaly.toml): which method the anomaly
// task runs and every threshold and size of the methods, the particle
// filter, the track gate and the alarm logic. Every key is optional (the
// defaults are the measured ones, documented in the file and in
// docs/anomaly.md); unknown keys are errors.
//
//   method = "dense"                  diff | sparse | dense | robust
//   max_disparity = 0                 px either way for all methods; 0 = each method's own
//   panorama_width, panorama_height   the anomaly panorama (720 x 128)
//   [diff]     threshold
//   [sparse]   grid_cols, grid_rows, window, pyramid_levels, max_iterations, epsilon,
//              max_disparity_px, max_vertical_px, max_residual, mask_radius, diff_threshold
//   [dense]    max_disparity, rgb_threshold, opening_size, occlusion_cost, truncation,
//              presmooth_sigma
//   [tracker]  particles, window, roulette_fraction, sigma_x_px, sigma_y_px, seed
//   [gate]     min_weight_share, min_anomaly_pixels, confirm_frames, lose_frames
//   [alarm]    same_object_azimuth_deg, same_object_route_m, max_step_deg
#include <filesystem>
#include <string_view>

#include "vigil/app/firmware.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

// Errors: "<source>:<line>:<column>: <what>" naming the key (syntax, unknown
// key, wrong type, out of range), or "<source>: [<method>]: <what>" when a
// method rejects its parameters as a whole.
Expected<AnomalyTaskParams> parseAnomalyConfig(std::string_view toml, std::string_view source_name);
// As parseAnomalyConfig; also fails when the file cannot be read.
Expected<AnomalyTaskParams> loadAnomalyConfig(const std::filesystem::path& path);

}  // namespace vigil::app
