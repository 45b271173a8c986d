// vigil icc: azimuth cross-correlation of two images (paper §3.3).
//
//   vigil icc --ref A --live B [--camera F.toml] [--fov DEG] --json
//
// Without --camera the inputs are panoramas (any W x H, colour or grey, same
// size); with it they are raw camera images, unwarped first. Sign: if
// live = np.roll(ref, k, axis=1), shift_deg = +k * 360 / W.
#include <array>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/image_io.hpp"
#include "vigil/dsp/panorama_matcher.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace vigil::app {

namespace {

struct IccOptions {
  std::string ref_path;
  std::string live_path;
  std::string camera_path;
  double fov_deg = 360.0;
  double operator_strip_deg = 0.0;
  float sigma_floor = dsp::PatchNormaliseParams{}.sigma_floor;
  int max_peaks = 8;
  bool json = false;
};

constexpr const char* kName = "icc";

int runIcc(const IccOptions& opt) {
  if (!(opt.fov_deg > 0.0 && opt.fov_deg <= 360.0))
    return badInput(kName, "--fov must be in (0, 360] degrees, got " + std::to_string(opt.fov_deg));
  if (!(opt.operator_strip_deg >= 0.0 && opt.operator_strip_deg < 360.0))
    return badInput(kName, "--operator-strip must be in [0, 360) degrees");
  if (opt.max_peaks < 1 || opt.max_peaks > 64) return badInput(kName, "--max-peaks must be in 1..64");

  auto pair = readImagePair(opt.ref_path, opt.live_path, cv::IMREAD_COLOR);
  if (!pair) return badInput(kName, pair.error().message);
  const cv::Mat& ref = pair->first;
  const cv::Mat& live = pair->second;

  cv::Mat ref_pano = ref;
  cv::Mat live_pano = live;
  if (!opt.camera_path.empty()) {
    auto camera = loadCameraConfig(opt.camera_path);
    if (!camera) return badInput(kName, camera.error().message);
    if (ref.cols != camera->image_width || ref.rows != camera->image_height)
      return badInput(kName, "image size " + sizeText(ref) + " does not match the camera file " +
                                 opt.camera_path + " (" + std::to_string(camera->image_width) + "x" +
                                 std::to_string(camera->image_height) + ")");
    auto unwarper = dsp::Unwarper::create(camera->model, ref.size(), camera->panorama);
    if (!unwarper) return badInput(kName, opt.camera_path + ": " + unwarper.error().message);
    unwarper->unwarp(ref, ref_pano);
    unwarper->unwarp(live, live_pano);
  }
  cv::Mat ref_grey;
  cv::Mat live_grey;
  cv::cvtColor(ref_pano, ref_grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(live_pano, live_grey, cv::COLOR_BGR2GRAY);

  const dsp::IccMasks masks{opt.fov_deg, opt.operator_strip_deg};
  const dsp::PatchNormaliseParams norm{dsp::PatchNormaliseParams{}.window, opt.sigma_floor};
  if (ref_grey.cols < norm.window)
    return badInput(kName, "panorama narrower than the 17-pixel normalisation window");
  dsp::PanoramaMatcher matcher(ref_grey.cols, ref_grey.rows, masks, norm);
  matcher.setReference(ref_grey);
  std::array<dsp::IccPeak, 64> peaks{};
  const std::size_t n =
      matcher.match(live_grey, std::span(peaks).first(static_cast<std::size_t>(opt.max_peaks)));
  const double deg_per_col = 360.0 / ref_grey.cols;

  nlohmann::json out;
  if (n == 0) {
    // No positive local maximum at all: report it rather than invent a shift.
    out["shift_deg"] = nullptr;
    out["score"] = nullptr;
  } else {
    out["shift_deg"] = peaks[0].shift_columns * deg_per_col;
    out["score"] = peaks[0].score;
  }
  out["peaks"] = nlohmann::json::array();
  for (std::size_t i = 0; i < n; ++i)
    out["peaks"].push_back({{"shift_deg", peaks[i].shift_columns * deg_per_col}, {"score", peaks[i].score}});
  if (opt.json) {
    std::cout << out.dump() << "\n";
  } else if (n == 0) {
    std::cout << "no correlation peak above 0\n";
  } else {
    std::cout << "shift " << peaks[0].shift_columns * deg_per_col << " deg (score " << peaks[0].score << ", "
              << n << " peaks; panorama " << ref_grey.cols << "x" << ref_grey.rows << ")\n";
  }
  return kExitOk;
}

}  // namespace

Command addIccCommand(CLI::App& app) {
  auto opt = std::make_shared<IccOptions>();
  auto* sub = app.add_subcommand(
      kName, "Azimuth shift between a reference and a live image by FFT cross-correlation");
  sub->add_option("--ref", opt->ref_path, "Reference image (panorama, or raw with --camera)")->required();
  sub->add_option("--live", opt->live_path, "Live image, same size")->required();
  sub->add_option("--camera", opt->camera_path,
                  "Camera file (TOML): inputs are raw camera images, unwarped first");
  sub->add_option("--fov", opt->fov_deg, "Use only this many degrees of the live image around straight ahead")
      ->capture_default_str();
  sub->add_option("--operator-strip", opt->operator_strip_deg,
                  "Exclude this many degrees centred behind the robot from both images")
      ->capture_default_str();
  sub->add_option("--sigma-floor", opt->sigma_floor, "Patch normalisation sigma floor (grey levels)")
      ->capture_default_str();
  sub->add_option("--max-peaks", opt->max_peaks, "Report at most this many peaks")->capture_default_str();
  sub->add_flag("--json", opt->json, "Print JSON: {shift_deg, score, peaks:[{shift_deg, score}]}");
  return {sub, [opt] { return runIcc(*opt); }};
}

}  // namespace vigil::app
