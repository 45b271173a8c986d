// config/anomaly.toml and its parser (app/anomaly_config.hpp).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "vigil/app/anomaly_config.hpp"

namespace vigil::app {
namespace {

Expected<AnomalyTaskParams> parse(const std::string& text) {
  return parseAnomalyConfig(text, "a.toml");
}

std::string errorOf(const std::string& text) {
  auto r = parse(text);
  EXPECT_FALSE(r) << text;
  return r ? std::string() : r.error().message;
}

TEST(AnomalyConfig, ShippedFileEqualsTheBuiltInDefaults) {
  auto r = loadAnomalyConfig(std::filesystem::path(VIGIL_SOURCE_DIR) / "config/anomaly.toml");
  ASSERT_TRUE(r) << r.error().message;
  const AnomalyTaskParams d;
  EXPECT_EQ(r->method, d.method);
  EXPECT_EQ(r->panorama_width, d.panorama_width);
  EXPECT_EQ(r->panorama_height, d.panorama_height);
  EXPECT_EQ(r->detector.max_disparity_px, d.detector.max_disparity_px);
  EXPECT_EQ(r->detector.diff.threshold, d.detector.diff.threshold);
  const auto &s = r->detector.sparse, &ds = d.detector.sparse;
  EXPECT_EQ(s.grid_cols, ds.grid_cols);
  EXPECT_EQ(s.grid_rows, ds.grid_rows);
  EXPECT_EQ(s.window, ds.window);
  EXPECT_EQ(s.pyramid_levels, ds.pyramid_levels);
  EXPECT_EQ(s.max_iterations, ds.max_iterations);
  EXPECT_DOUBLE_EQ(s.epsilon, ds.epsilon);
  EXPECT_FLOAT_EQ(s.max_disparity_px, ds.max_disparity_px);
  EXPECT_FLOAT_EQ(s.max_vertical_px, ds.max_vertical_px);
  EXPECT_FLOAT_EQ(s.max_residual, ds.max_residual);
  EXPECT_FLOAT_EQ(s.mask_radius, ds.mask_radius);
  EXPECT_EQ(s.diff_threshold, ds.diff_threshold);
  const auto &e = r->detector.dense, &de = d.detector.dense;
  EXPECT_EQ(e.max_disparity, de.max_disparity);
  EXPECT_EQ(e.rgb_threshold, de.rgb_threshold);
  EXPECT_EQ(e.opening_size, de.opening_size);
  EXPECT_EQ(e.stereo.occlusion_cost, de.stereo.occlusion_cost);
  EXPECT_EQ(e.stereo.truncation, de.stereo.truncation);
  EXPECT_DOUBLE_EQ(e.stereo.presmooth_sigma, de.stereo.presmooth_sigma);
  const auto &b = r->detector.robust, &db = d.detector.robust;
  EXPECT_EQ(b.max_disparity, db.max_disparity);
  EXPECT_EQ(b.normalise.window, db.normalise.window);
  EXPECT_FLOAT_EQ(b.normalise.sigma_floor, db.normalise.sigma_floor);
  EXPECT_DOUBLE_EQ(b.z_scale, db.z_scale);
  EXPECT_EQ(b.stereo.occlusion_cost, db.stereo.occlusion_cost);
  EXPECT_EQ(b.stereo.truncation, db.stereo.truncation);
  EXPECT_DOUBLE_EQ(b.stereo.presmooth_sigma, db.stereo.presmooth_sigma);
  EXPECT_DOUBLE_EQ(b.structure_threshold, db.structure_threshold);
  EXPECT_DOUBLE_EQ(b.chroma_threshold, db.chroma_threshold);
  EXPECT_EQ(b.chroma_min_sum, db.chroma_min_sum);
  EXPECT_DOUBLE_EQ(b.brightness_threshold, db.brightness_threshold);
  EXPECT_EQ(b.gain_cell, db.gain_cell);
  EXPECT_EQ(b.gain_median_cells, db.gain_median_cells);
  EXPECT_EQ(b.gain_support_cells, db.gain_support_cells);
  EXPECT_DOUBLE_EQ(b.gain_support_log, db.gain_support_log);
  EXPECT_DOUBLE_EQ(b.min_evidence_fraction, db.min_evidence_fraction);
  EXPECT_EQ(b.score_window, db.score_window);
  EXPECT_EQ(b.opening_size, db.opening_size);
  EXPECT_EQ(b.min_blob_area, db.min_blob_area);
  EXPECT_DOUBLE_EQ(b.colour_threshold, db.colour_threshold);
  EXPECT_EQ(b.ignore_bottom_rows, db.ignore_bottom_rows);
  EXPECT_EQ(b.chroma_neighbourhood, db.chroma_neighbourhood);
  EXPECT_DOUBLE_EQ(b.seed_threshold, db.seed_threshold);
  EXPECT_DOUBLE_EQ(b.grow_threshold, db.grow_threshold);
  EXPECT_EQ(b.min_seed_pixels, db.min_seed_pixels);
  EXPECT_EQ(b.grow_into_bottom_rows, db.grow_into_bottom_rows);
  EXPECT_DOUBLE_EQ(b.colour_seed_threshold, db.colour_seed_threshold);
  EXPECT_EQ(b.azimuth_wrap, db.azimuth_wrap);
  EXPECT_EQ(b.wrap_columns, db.wrap_columns);
  EXPECT_DOUBLE_EQ(b.texture_threshold, db.texture_threshold);
  EXPECT_DOUBLE_EQ(b.texture_offset, db.texture_offset);
  EXPECT_DOUBLE_EQ(b.texture_floor, db.texture_floor);
  EXPECT_DOUBLE_EQ(b.agreement_threshold, db.agreement_threshold);
  EXPECT_EQ(b.agreement_dilate, db.agreement_dilate);
  EXPECT_DOUBLE_EQ(b.agreed_seed_threshold, db.agreed_seed_threshold);
  EXPECT_EQ(b.agreed_min_seed_pixels, db.agreed_min_seed_pixels);
  EXPECT_DOUBLE_EQ(b.upright_min_aspect, db.upright_min_aspect);
  EXPECT_EQ(b.upright_min_rows, db.upright_min_rows);
  EXPECT_DOUBLE_EQ(b.upright_min_mean, db.upright_min_mean);
  EXPECT_EQ(r->tracker.particles, d.tracker.particles);
  EXPECT_EQ(r->tracker.window, d.tracker.window);
  EXPECT_DOUBLE_EQ(r->tracker.roulette_fraction, d.tracker.roulette_fraction);
  EXPECT_FLOAT_EQ(r->tracker.sigma_x_px, d.tracker.sigma_x_px);
  EXPECT_FLOAT_EQ(r->tracker.sigma_y_px, d.tracker.sigma_y_px);
  EXPECT_FLOAT_EQ(r->tracker.tie_share, d.tracker.tie_share);
  EXPECT_EQ(r->targets, d.targets);
  EXPECT_EQ(r->tracker.seed, d.tracker.seed);
  EXPECT_FLOAT_EQ(r->gate.min_weight_share, d.gate.min_weight_share);
  EXPECT_EQ(r->gate.min_anomaly_pixels, d.gate.min_anomaly_pixels);
  EXPECT_EQ(r->gate.confirm_frames, d.gate.confirm_frames);
  EXPECT_EQ(r->gate.confirm_window, d.gate.confirm_window);
  EXPECT_EQ(r->gate.saturated_window_pixels, d.gate.saturated_window_pixels);
  EXPECT_EQ(r->gate.lose_frames, d.gate.lose_frames);
  EXPECT_DOUBLE_EQ(r->alarm.same_object_azimuth_deg, d.alarm.same_object_azimuth_deg);
  EXPECT_DOUBLE_EQ(r->alarm.same_object_route_m, d.alarm.same_object_route_m);
  EXPECT_DOUBLE_EQ(r->alarm.max_step_deg, d.alarm.max_step_deg);
  EXPECT_DOUBLE_EQ(r->alarm.same_object_gap_s, d.alarm.same_object_gap_s);
  EXPECT_DOUBLE_EQ(r->alarm.camera_height_m, d.alarm.camera_height_m);
  EXPECT_DOUBLE_EQ(r->alarm.max_range_m, d.alarm.max_range_m);
  EXPECT_DOUBLE_EQ(r->alarm.same_place_m, d.alarm.same_place_m);
  EXPECT_DOUBLE_EQ(r->alarm.range_error_fraction, d.alarm.range_error_fraction);
  EXPECT_DOUBLE_EQ(r->alarm.walking_speed_mps, d.alarm.walking_speed_mps);
  EXPECT_DOUBLE_EQ(r->alarm.moving_speed_mps, d.alarm.moving_speed_mps);
  EXPECT_DOUBLE_EQ(r->alarm.implausible_speed_mps, d.alarm.implausible_speed_mps);
  EXPECT_DOUBLE_EQ(r->alarm.alarm_after_s, d.alarm.alarm_after_s);
  EXPECT_DOUBLE_EQ(r->alarm.settle_m, d.alarm.settle_m);
  EXPECT_DOUBLE_EQ(r->alarm.person_min_height_m, d.alarm.person_min_height_m);
}

TEST(AnomalyConfig, EmptyFileGivesTheDefaults) {
  auto r = parse("");
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->method, "robust");
}

TEST(AnomalyConfig, ValuesAreRead) {
  auto r = parse("method = \"sparse\"\n[dense]\nrgb_threshold = 60\n[gate]\nconfirm_frames = 4\n");
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->method, "sparse");
  EXPECT_EQ(r->detector.dense.rgb_threshold, 60);
  EXPECT_EQ(r->gate.confirm_frames, 4);
  EXPECT_EQ(r->gate.confirm_window, 5);  // 4 of the last 5
  auto m = parse("[gate]\nconfirm_frames = 3\nconfirm_window = 5\n");
  ASSERT_TRUE(m) << m.error().message;
  EXPECT_EQ(m->gate.confirm_window, 5);
}

TEST(AnomalyConfig, ErrorsNameTheFileLineAndKey) {
  EXPECT_EQ(errorOf("[dense]\nrgb_treshold = 60\n").rfind("a.toml:2:", 0), 0u);
  EXPECT_NE(errorOf("[dense]\nrgb_treshold = 60\n").find("unknown key 'dense.rgb_treshold'"),
            std::string::npos);
  EXPECT_NE(errorOf("[dense]\nrgb_threshold = \"high\"\n").find("'dense.rgb_threshold' must be an integer"),
            std::string::npos);
  EXPECT_NE(errorOf("[gate]\nconfirm_frames = 3\nconfirm_window = 2\n")
                .find("'gate.confirm_window' must be in [confirm_frames, 32]"),
            std::string::npos);
  EXPECT_NE(errorOf("[gate]\nconfirm_window = 33\n").find("'gate.confirm_window' must be in"),
            std::string::npos);
  EXPECT_NE(errorOf("[tracker]\nwindow = 24\n").find("'tracker.window' must be odd"), std::string::npos);
  EXPECT_NE(errorOf("[tracker]\ntie_share = 0\n").find("'tracker.tie_share' must be in (0, 1]"),
            std::string::npos);
  EXPECT_NE(errorOf("[tracker]\ntargets = 5\n").find("'tracker.targets' must be at most 4"),
            std::string::npos);
  EXPECT_NE(errorOf("[tracker]\ntargets = 0\n").find("'tracker.targets'"), std::string::npos);
  EXPECT_NE(errorOf("[gate]\nmin_weight_share = 1.5\n").find("a.toml:2"), std::string::npos);
  EXPECT_NE(errorOf("method = \"magic\"\n").find("unknown anomaly method 'magic'"), std::string::npos);
  EXPECT_NE(errorOf("[dense]\nopening_size = 4\n").find("[dense]"), std::string::npos);
  EXPECT_NE(errorOf("[dense\n").find("a.toml:1"), std::string::npos);
  EXPECT_NE(errorOf("colour = 3\n").find("unknown key 'colour'"), std::string::npos);
}

TEST(AnomalyConfig, MissingFileIsAnError) {
  auto r = loadAnomalyConfig("/nonexistent/anomaly.toml");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("cannot open anomaly file"), std::string::npos);
}

}  // namespace
}  // namespace vigil::app
