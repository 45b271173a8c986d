// `vigil unwarp`: raw camera image -> azimuth-elevation panorama
// (docs/algorithms.md §1.2).
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace vigil::app {
namespace {

constexpr const char* kName = "unwarp";

struct Options {
  std::string camera;
  std::string in;
  std::string out;
  int width = 0;
  int height = 0;
  CLI::Option* width_opt = nullptr;
  CLI::Option* height_opt = nullptr;
};

int run(const Options& opt) {
  auto cfg = loadCameraConfig(opt.camera);
  if (!cfg) return badInput(kName, cfg.error().message);
  dsp::PanoramaSpec spec = cfg->panorama;
  if (opt.width_opt->count() > 0) {
    if (opt.width < 8 || opt.width > 16384)
      return badInput(kName, "--width must be in [8, 16384] (got " + std::to_string(opt.width) + ")");
    spec.width = opt.width;
  }
  if (opt.height_opt->count() > 0) {
    if (opt.height < 1 || opt.height > 16384)
      return badInput(kName, "--height must be in [1, 16384] (got " + std::to_string(opt.height) + ")");
    spec.height = opt.height;
  }

  std::error_code ec;
  if (!std::filesystem::is_regular_file(opt.in, ec))
    return badInput(kName, "cannot read image '" + opt.in + "': no such file");
  const cv::Mat raw = cv::imread(opt.in, cv::IMREAD_UNCHANGED);
  if (raw.empty()) return badInput(kName, "cannot decode image '" + opt.in + "'");
  if (raw.cols != cfg->image_width || raw.rows != cfg->image_height)
    return badInput(kName, "image '" + opt.in + "' is " + std::to_string(raw.cols) + "x" +
                               std::to_string(raw.rows) + " but camera file '" + opt.camera + "' is for " +
                               std::to_string(cfg->image_width) + "x" + std::to_string(cfg->image_height));

  auto unwarper = dsp::Unwarper::create(cfg->model, raw.size(), spec);
  if (!unwarper) return badInput(kName, opt.camera + ": " + unwarper.error().message);
  cv::Mat pano;
  unwarper->unwarp(raw, pano);

  bool written = false;
  try {
    written = cv::imwrite(opt.out, pano);
  } catch (const cv::Exception& e) {
    return badInput(kName, "cannot write '" + opt.out + "': " + e.err);
  }
  if (!written)
    return badInput(kName, "cannot write '" + opt.out + "' (unknown extension or unwritable path)");
  return kExitOk;
}

}  // namespace

Command addUnwarpCommand(CLI::App& app) {
  auto* sub = app.add_subcommand(kName, "Unwarp a raw camera image into an azimuth-elevation panorama");
  auto opt = std::make_shared<Options>();
  sub->add_option("--camera", opt->camera, "camera file (TOML, config/cameras/)")->required();
  sub->add_option("--in", opt->in, "raw camera image")->required();
  sub->add_option("--out", opt->out, "panorama image to write (e.g. .png)")->required();
  opt->width_opt = sub->add_option("--width", opt->width,
                                   "panorama width (columns of azimuth); default from the camera file");
  opt->height_opt = sub->add_option("--height", opt->height,
                                    "panorama height (rows of elevation); default from the camera file");
  return {sub, [opt] { return run(*opt); }};
}

}  // namespace vigil::app
