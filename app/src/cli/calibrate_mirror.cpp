// `vigil calibrate-mirror`: mirror centre and ring radii from one raw image
// (docs/algorithms.md §1.2).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/dsp/mirror_calibration.hpp"

namespace vigil::app {
namespace {

constexpr const char* kName = "calibrate-mirror";

// Defaults for a camera file written from a calibration alone. The paper's
// mirror (Chahl & Srinivasan equiangular profile, paper §2) sees up to +48 deg
// at its rim and straight down (-90 deg) at the image centre, with radius
// linear in elevation; the inner ring edge's elevation follows from that law.
constexpr double kRimElevationDeg = 48.0;
constexpr double kCentreElevationDeg = -90.0;

struct Options {
  std::string in;
  bool json = false;
  std::string write_camera;
};

double round3(double v) {
  return std::round(v * 1000.0) / 1000.0;
}

int run(const Options& opt) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(opt.in, ec))
    return badInput(kName, "cannot read image '" + opt.in + "': no such file");
  const cv::Mat image = cv::imread(opt.in, cv::IMREAD_COLOR);
  if (image.empty()) return badInput(kName, "cannot decode image '" + opt.in + "'");

  auto cal = dsp::calibrateMirror(image);
  if (!cal) return badInput(kName, opt.in + ": " + cal.error().message);

  if (!opt.write_camera.empty()) {
    CameraConfig cfg;
    dsp::CatadioptricModel m;
    m.cx_px = cal->cx_px;
    m.cy_px = cal->cy_px;
    m.r_inner_px = cal->r_inner_px;
    m.r_outer_px = cal->r_outer_px;
    m.elevation_outer_deg = kRimElevationDeg;
    m.elevation_inner_deg =
        kCentreElevationDeg + (kRimElevationDeg - kCentreElevationDeg) * cal->r_inner_px / cal->r_outer_px;
    m.forward_angle_deg = 90.0;  // up in the image: the support rod (down) is then behind
    m.flip = true;               // camera looking up into the mirror
    cfg.model = m;
    cfg.image_width = image.cols;
    cfg.image_height = image.rows;
    cfg.panorama = dsp::PanoramaSpec{};  // 360x64, the navigation default
    std::ofstream out(opt.write_camera, std::ios::binary | std::ios::trunc);
    if (!out) return badInput(kName, "cannot write camera file '" + opt.write_camera + "'");
    out << "# Written by `vigil calibrate-mirror --in " << opt.in << "`.\n"
        << "# Centre and radii are calibrated; elevations, forward direction and flip are defaults: check "
           "them.\n"
        << formatCameraConfig(cfg);
    out.close();
    if (!out) return badInput(kName, "cannot write camera file '" + opt.write_camera + "'");
  }

  if (opt.json) {
    nlohmann::ordered_json j;
    j["cx"] = round3(cal->cx_px);
    j["cy"] = round3(cal->cy_px);
    j["r_inner"] = round3(cal->r_inner_px);
    j["r_outer"] = round3(cal->r_outer_px);
    std::cout << j.dump() << "\n";
  } else {
    char line[256];
    std::snprintf(line, sizeof line,
                  "mirror centre (%.2f, %.2f) px, inner radius %.2f px, outer radius %.2f px "
                  "(rim found on %.0f%% of the rays that can see it, rms %.2f px)",
                  cal->cx_px, cal->cy_px, cal->r_inner_px, cal->r_outer_px, 100.0 * cal->rim_support,
                  cal->rim_rms_px);
    std::cout << line << "\n";
  }
  return kExitOk;
}

}  // namespace

Command addCalibrateMirrorCommand(CLI::App& app) {
  auto* sub =
      app.add_subcommand(kName, "Estimate the mirror centre and ring radii from one raw catadioptric image");
  auto opt = std::make_shared<Options>();
  sub->add_option("--in", opt->in, "raw mirror image (any format OpenCV reads)")->required();
  sub->add_flag("--json", opt->json, "print {\"cx\", \"cy\", \"r_inner\", \"r_outer\"} (pixels) as JSON");
  sub->add_option("--write-camera", opt->write_camera,
                  "also write a camera file (TOML) usable by unwarp/icc");
  return {sub, [opt] { return run(*opt); }};
}

}  // namespace vigil::app
