// The anomaly-detection file (config/anomaly.toml), read with toml++.
#include "vigil/app/anomaly_config.hpp"

#include <string>

#include <toml++/toml.h>

#include "toml_reader.hpp"
#include "vigil/dsp/anomaly_factory.hpp"

namespace vigil::app {

namespace {

using detail::location;
using detail::Reader;

float toFloat(double v) {
  return static_cast<float>(v);
}

void readDiff(Reader& rd, const toml::table& t, dsp::DiffParams& p) {
  rd.checkKeys(t, "diff", {"threshold"});
  p.threshold = rd.integer(t, "diff", "threshold", 0, p.threshold);
}

void readSparse(Reader& rd, const toml::table& t, dsp::SparseLkParams& p) {
  rd.checkKeys(t, "sparse",
               {"grid_cols", "grid_rows", "window", "pyramid_levels", "max_iterations", "epsilon",
                "max_disparity_px", "max_vertical_px", "max_residual", "mask_radius", "diff_threshold"});
  p.grid_cols = rd.integer(t, "sparse", "grid_cols", 1, p.grid_cols);
  p.grid_rows = rd.integer(t, "sparse", "grid_rows", 1, p.grid_rows);
  p.window = rd.integer(t, "sparse", "window", 3, p.window);
  p.pyramid_levels = rd.integer(t, "sparse", "pyramid_levels", 1, p.pyramid_levels);
  p.max_iterations = rd.integer(t, "sparse", "max_iterations", 1, p.max_iterations);
  p.epsilon = rd.number(t, "sparse", "epsilon", p.epsilon);
  p.max_disparity_px = toFloat(rd.number(t, "sparse", "max_disparity_px", p.max_disparity_px));
  p.max_vertical_px = toFloat(rd.number(t, "sparse", "max_vertical_px", p.max_vertical_px));
  p.max_residual = toFloat(rd.number(t, "sparse", "max_residual", p.max_residual));
  p.mask_radius = toFloat(rd.number(t, "sparse", "mask_radius", p.mask_radius));
  p.diff_threshold = rd.integer(t, "sparse", "diff_threshold", 0, p.diff_threshold);
}

void readDense(Reader& rd, const toml::table& t, dsp::DenseAnomalyParams& p) {
  rd.checkKeys(
      t, "dense",
      {"max_disparity", "rgb_threshold", "opening_size", "occlusion_cost", "truncation", "presmooth_sigma"});
  p.max_disparity = rd.integer(t, "dense", "max_disparity", 0, p.max_disparity);
  p.rgb_threshold = rd.integer(t, "dense", "rgb_threshold", 0, p.rgb_threshold);
  p.opening_size = rd.integer(t, "dense", "opening_size", 1, p.opening_size);
  p.stereo.occlusion_cost = rd.integer(t, "dense", "occlusion_cost", 0, p.stereo.occlusion_cost);
  p.stereo.truncation = rd.integer(t, "dense", "truncation", 1, p.stereo.truncation);
  p.stereo.presmooth_sigma = rd.number(t, "dense", "presmooth_sigma", p.stereo.presmooth_sigma);
}

void readRobust(Reader& rd, const toml::table& t, dsp::RobustAnomalyParams& p) {
  rd.checkKeys(t, "robust", {"max_disparity",         "normalise_window",
                             "normalise_sigma_floor", "z_scale",
                             "occlusion_cost",        "truncation",
                             "presmooth_sigma",       "structure_threshold",
                             "chroma_threshold",      "chroma_min_sum",
                             "brightness_threshold",  "colour_threshold",
                             "min_evidence_fraction", "gain_cell",
                             "gain_median_cells",     "gain_support_cells",
                             "gain_support_log",      "score_window",
                             "opening_size",          "min_blob_area",
                             "ignore_bottom_rows",    "seed_threshold",
                             "grow_threshold",        "min_seed_pixels",
                             "grow_into_bottom_rows", "colour_seed_threshold",
                             "chroma_neighbourhood",  "azimuth_wrap",
                             "wrap_columns",          "texture_threshold",
                             "texture_offset",        "texture_floor",
                             "agreement_threshold",   "agreement_dilate",
                             "agreed_seed_threshold", "agreed_min_seed_pixels",
                             "upright_min_aspect",    "upright_min_rows",
                             "upright_min_mean"});
  p.max_disparity = rd.integer(t, "robust", "max_disparity", 0, p.max_disparity);
  p.normalise.window = rd.integer(t, "robust", "normalise_window", 1, p.normalise.window);
  p.normalise.sigma_floor = toFloat(rd.number(t, "robust", "normalise_sigma_floor", p.normalise.sigma_floor));
  p.z_scale = rd.number(t, "robust", "z_scale", p.z_scale);
  p.stereo.occlusion_cost = rd.integer(t, "robust", "occlusion_cost", 0, p.stereo.occlusion_cost);
  p.stereo.truncation = rd.integer(t, "robust", "truncation", 1, p.stereo.truncation);
  p.stereo.presmooth_sigma = rd.number(t, "robust", "presmooth_sigma", p.stereo.presmooth_sigma);
  p.structure_threshold = rd.number(t, "robust", "structure_threshold", p.structure_threshold);
  p.chroma_threshold = rd.number(t, "robust", "chroma_threshold", p.chroma_threshold);
  p.chroma_min_sum = rd.integer(t, "robust", "chroma_min_sum", 0, p.chroma_min_sum);
  p.brightness_threshold = rd.number(t, "robust", "brightness_threshold", p.brightness_threshold);
  p.colour_threshold = rd.number(t, "robust", "colour_threshold", p.colour_threshold);
  p.min_evidence_fraction = rd.number(t, "robust", "min_evidence_fraction", p.min_evidence_fraction);
  p.gain_cell = rd.integer(t, "robust", "gain_cell", 2, p.gain_cell);
  p.gain_median_cells = rd.integer(t, "robust", "gain_median_cells", 1, p.gain_median_cells);
  p.gain_support_cells = rd.integer(t, "robust", "gain_support_cells", 0, p.gain_support_cells);
  p.gain_support_log = rd.number(t, "robust", "gain_support_log", p.gain_support_log);
  p.score_window = rd.integer(t, "robust", "score_window", 1, p.score_window);
  p.opening_size = rd.integer(t, "robust", "opening_size", 1, p.opening_size);
  p.min_blob_area = rd.integer(t, "robust", "min_blob_area", 0, p.min_blob_area);
  p.ignore_bottom_rows = rd.integer(t, "robust", "ignore_bottom_rows", 0, p.ignore_bottom_rows);
  p.seed_threshold = rd.number(t, "robust", "seed_threshold", p.seed_threshold);
  p.grow_threshold = rd.number(t, "robust", "grow_threshold", p.grow_threshold);
  p.min_seed_pixels = rd.integer(t, "robust", "min_seed_pixels", 1, p.min_seed_pixels);
  p.grow_into_bottom_rows = rd.boolean(t, "robust", "grow_into_bottom_rows", p.grow_into_bottom_rows);
  p.colour_seed_threshold = rd.number(t, "robust", "colour_seed_threshold", p.colour_seed_threshold);
  p.chroma_neighbourhood = rd.boolean(t, "robust", "chroma_neighbourhood", p.chroma_neighbourhood);
  p.azimuth_wrap = rd.boolean(t, "robust", "azimuth_wrap", p.azimuth_wrap);
  p.wrap_columns = rd.integer(t, "robust", "wrap_columns", 0, p.wrap_columns);
  p.texture_threshold = rd.number(t, "robust", "texture_threshold", p.texture_threshold);
  p.texture_offset = rd.number(t, "robust", "texture_offset", p.texture_offset);
  p.texture_floor = rd.number(t, "robust", "texture_floor", p.texture_floor);
  p.agreement_threshold = rd.number(t, "robust", "agreement_threshold", p.agreement_threshold);
  p.agreement_dilate = rd.integer(t, "robust", "agreement_dilate", 1, p.agreement_dilate);
  p.agreed_seed_threshold = rd.number(t, "robust", "agreed_seed_threshold", p.agreed_seed_threshold);
  p.agreed_min_seed_pixels = rd.integer(t, "robust", "agreed_min_seed_pixels", 1, p.agreed_min_seed_pixels);
  p.upright_min_aspect = rd.number(t, "robust", "upright_min_aspect", p.upright_min_aspect);
  p.upright_min_rows = rd.integer(t, "robust", "upright_min_rows", 1, p.upright_min_rows);
  p.upright_min_mean = rd.number(t, "robust", "upright_min_mean", p.upright_min_mean);
}

void readTracker(Reader& rd, const toml::table& t, dsp::ParticleTrackerParams& p, int& targets) {
  rd.checkKeys(t, "tracker",
               {"particles", "window", "roulette_fraction", "sigma_x_px", "sigma_y_px", "tie_share", "seed",
                "targets"});
  targets = rd.integer(t, "tracker", "targets", 1, targets);
  if (targets > kMaxTrackTargets)
    rd.fail(rd.regionOf(t, "targets"),
            "'tracker.targets' must be at most " + std::to_string(kMaxTrackTargets));
  p.particles = rd.integer(t, "tracker", "particles", 1, p.particles);
  p.window = rd.integer(t, "tracker", "window", 1, p.window);
  if (p.window % 2 == 0) rd.fail(rd.regionOf(t, "window"), "'tracker.window' must be odd");
  p.roulette_fraction = rd.number(t, "tracker", "roulette_fraction", p.roulette_fraction);
  if (p.roulette_fraction < 0.0 || p.roulette_fraction > 1.0)
    rd.fail(rd.regionOf(t, "roulette_fraction"), "'tracker.roulette_fraction' must be in [0, 1]");
  p.sigma_x_px = toFloat(rd.number(t, "tracker", "sigma_x_px", p.sigma_x_px));
  p.sigma_y_px = toFloat(rd.number(t, "tracker", "sigma_y_px", p.sigma_y_px));
  p.tie_share = toFloat(rd.number(t, "tracker", "tie_share", p.tie_share));
  if (!(p.tie_share > 0.0f && p.tie_share <= 1.0f))
    rd.fail(rd.regionOf(t, "tie_share"), "'tracker.tie_share' must be in (0, 1]");
  p.seed = static_cast<std::uint64_t>(rd.integer(t, "tracker", "seed", 0, static_cast<int>(p.seed)));
}

void readGate(Reader& rd, const toml::table& t, dsp::TrackGateParams& p) {
  rd.checkKeys(t, "gate",
               {"min_weight_share", "min_anomaly_pixels", "saturated_window_pixels", "confirm_frames",
                "confirm_window", "lose_frames"});
  p.min_weight_share = toFloat(rd.number(t, "gate", "min_weight_share", p.min_weight_share));
  if (p.min_weight_share < 0.0f || p.min_weight_share >= 1.0f)
    rd.fail(rd.regionOf(t, "min_weight_share"), "'gate.min_weight_share' must be in [0, 1)");
  p.min_anomaly_pixels = rd.integer(t, "gate", "min_anomaly_pixels", 1, p.min_anomaly_pixels);
  p.saturated_window_pixels = rd.integer(t, "gate", "saturated_window_pixels", 1, p.saturated_window_pixels);
  p.confirm_frames = rd.integer(t, "gate", "confirm_frames", 1, p.confirm_frames);
  p.confirm_window = rd.integer(t, "gate", "confirm_window", 1, p.confirm_window);
  if (t.contains("confirm_window") && (p.confirm_window < p.confirm_frames || p.confirm_window > 32))
    rd.fail(rd.regionOf(t, "confirm_window"), "'gate.confirm_window' must be in [confirm_frames, 32]");
  p.lose_frames = rd.integer(t, "gate", "lose_frames", 1, p.lose_frames);
}

void readAlarm(Reader& rd, const toml::table& t, AlarmParams& p) {
  rd.checkKeys(
      t, "alarm",
      {"same_object_azimuth_deg", "same_object_route_m", "same_object_gap_s", "max_step_deg",
       "camera_height_m", "max_range_m", "same_place_m", "range_error_fraction", "walking_speed_mps",
       "moving_speed_mps", "implausible_speed_mps", "alarm_after_s", "settle_m", "person_min_height_m"});
  p.same_object_azimuth_deg = rd.number(t, "alarm", "same_object_azimuth_deg", p.same_object_azimuth_deg);
  p.same_object_route_m = rd.number(t, "alarm", "same_object_route_m", p.same_object_route_m);
  p.same_object_gap_s = rd.number(t, "alarm", "same_object_gap_s", p.same_object_gap_s);
  p.max_step_deg = rd.number(t, "alarm", "max_step_deg", p.max_step_deg);
  p.camera_height_m = rd.numberIn(t, "alarm", "camera_height_m", p.camera_height_m, 0.05, 5.0);
  p.max_range_m = rd.numberIn(t, "alarm", "max_range_m", p.max_range_m, 0.5, 100.0);
  p.same_place_m = rd.numberIn(t, "alarm", "same_place_m", p.same_place_m, 0.0, 10.0);
  p.range_error_fraction = rd.numberIn(t, "alarm", "range_error_fraction", p.range_error_fraction, 0.0, 1.0);
  p.walking_speed_mps = rd.numberIn(t, "alarm", "walking_speed_mps", p.walking_speed_mps, 0.0, 10.0);
  p.moving_speed_mps = rd.numberIn(t, "alarm", "moving_speed_mps", p.moving_speed_mps, 0.0, 10.0);
  p.implausible_speed_mps =
      rd.numberIn(t, "alarm", "implausible_speed_mps", p.implausible_speed_mps, 0.0, 100.0);
  if (!(p.implausible_speed_mps > p.moving_speed_mps))
    rd.fail(rd.regionOf(t, "implausible_speed_mps"),
            "'alarm.implausible_speed_mps' must be above 'alarm.moving_speed_mps'");
  p.alarm_after_s = rd.numberIn(t, "alarm", "alarm_after_s", p.alarm_after_s, 0.0, 10.0);
  p.settle_m = rd.numberIn(t, "alarm", "settle_m", p.settle_m, 0.0, 100.0);
  p.person_min_height_m = rd.numberIn(t, "alarm", "person_min_height_m", p.person_min_height_m, 0.0, 5.0);
}

}  // namespace

Expected<AnomalyTaskParams> parseAnomalyConfig(std::string_view toml_text, std::string_view source_name) {
  auto parsed = detail::parseToml(toml_text, source_name);
  if (!parsed) return parsed.error();
  const toml::table& root = *parsed;
  Reader rd(source_name);
  AnomalyTaskParams p;
  rd.checkKeys(root, "",
               {"method", "max_disparity", "panorama_width", "panorama_height", "diff", "sparse", "dense",
                "robust", "tracker", "gate", "alarm"});
  if (root.contains("method")) p.method = rd.string(root, "", "method");
  p.detector.max_disparity_px = rd.integer(root, "", "max_disparity", 0, 0);
  p.panorama_width = rd.integer(root, "", "panorama_width", 8, p.panorama_width);
  p.panorama_height = rd.integer(root, "", "panorama_height", 1, p.panorama_height);
  if (const auto* t = rd.table(root, "", "diff", false)) readDiff(rd, *t, p.detector.diff);
  if (const auto* t = rd.table(root, "", "sparse", false)) readSparse(rd, *t, p.detector.sparse);
  if (const auto* t = rd.table(root, "", "dense", false)) readDense(rd, *t, p.detector.dense);
  if (const auto* t = rd.table(root, "", "robust", false)) readRobust(rd, *t, p.detector.robust);
  if (const auto* t = rd.table(root, "", "tracker", false)) readTracker(rd, *t, p.tracker, p.targets);
  if (const auto* t = rd.table(root, "", "gate", false)) readGate(rd, *t, p.gate);
  if (const auto* t = rd.table(root, "", "alarm", false)) readAlarm(rd, *t, p.alarm);
  if (rd.failed()) return rd.error();
  // Each method checks its own parameters as a whole (odd sizes, ranges).
  for (const std::string_view m : dsp::anomalyMethods())
    if (auto d = dsp::makeAnomalyDetector(m, p.detector); !d)
      return makeError(std::string(source_name) + ": [" + std::string(m) + "]: " + d.error().message);
  if (auto d = dsp::makeAnomalyDetector(p.method, p.detector); !d)
    return makeError(location(source_name, rd.regionOf(root, "method")) + ": " + d.error().message);
  return p;
}

Expected<AnomalyTaskParams> loadAnomalyConfig(const std::filesystem::path& path) {
  auto text = detail::readConfigText(path, "anomaly file");
  if (!text) return text.error();
  return parseAnomalyConfig(*text, path.string());
}

}  // namespace vigil::app
