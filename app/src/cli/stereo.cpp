// vigil stereo: per-scanline DP stereo of a rectified pair (paper §4.2;
// Scharstein & Szeliski 2002), Middlebury convention (left pixel x matches
// right pixel x - d).
//
//   vigil stereo --left L --right R --max-disparity D [--min-disparity 0]
//                --out DISP.png --scale S [--no-fill]
//
// Writes d * S as 8-bit (rounded, clamped to 0..255). Occluded pixels are
// filled from the background side as the Middlebury evaluation expects, or
// written as 0 with --no-fill.
#include <cmath>
#include <iostream>
#include <memory>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "vigil/app/cli.hpp"
#include "vigil/app/image_io.hpp"
#include "vigil/dsp/dp_stereo.hpp"

namespace vigil::app {

namespace {

struct StereoOptions {
  std::string left_path;
  std::string right_path;
  std::string out_path;
  int min_disparity = 0;
  int max_disparity = 0;
  double scale = 1.0;
  int occlusion_cost = dsp::DpStereoParams{}.occlusion_cost;
  int truncation = dsp::DpStereoParams{}.truncation;
  bool no_fill = false;
};

constexpr const char* kName = "stereo";

int runStereo(const StereoOptions& opt) {
  if (opt.min_disparity < -255 || opt.min_disparity > 255)
    return badInput(kName, "--min-disparity must be in -255..255, got " + std::to_string(opt.min_disparity));
  if (opt.max_disparity < opt.min_disparity || opt.max_disparity > 255 ||
      opt.max_disparity - opt.min_disparity > 255)
    return badInput(kName,
                    "--max-disparity must be in [--min-disparity, 255] and span at most 256 values, got " +
                        std::to_string(opt.max_disparity));
  if (!(opt.scale > 0.0 && std::isfinite(opt.scale)))
    return badInput(kName, "--scale must be a positive number, got " + std::to_string(opt.scale));
  dsp::DpStereoParams params;
  params.min_disparity = opt.min_disparity;
  params.max_disparity = opt.max_disparity;
  params.occlusion_cost = opt.occlusion_cost;
  params.truncation = opt.truncation;
  auto stereo = dsp::DpStereo::create(params);
  if (!stereo) return badInput(kName, stereo.error().message);

  auto pair = readImagePair(opt.left_path, opt.right_path, cv::IMREAD_COLOR);
  if (!pair) return badInput(kName, pair.error().message);
  const cv::Mat& left = pair->first;
  const cv::Mat& right = pair->second;
  if (left.cols < 2) return badInput(kName, "images must be at least 2 pixels wide");

  cv::Mat disparity;
  cv::Mat occluded;
  stereo->compute(left, right, disparity, occluded);
  if (!opt.no_fill) dsp::fillOcclusionsFromBackground(disparity, occluded);
  cv::Mat out;
  disparity.convertTo(out, CV_8U, opt.scale);  // rounds and saturates to 0..255
  if (opt.no_fill) out.setTo(0, occluded);
  auto written = writeImage(opt.out_path, out);
  if (!written) return badInput(kName, written.error().message);
  return kExitOk;
}

}  // namespace

Command addStereoCommand(CLI::App& app) {
  auto opt = std::make_shared<StereoOptions>();
  auto* sub =
      app.add_subcommand(kName, "Dense disparity of a rectified pair by per-scanline dynamic programming");
  sub->add_option("--left", opt->left_path, "Left (reference) image")->required();
  sub->add_option("--right", opt->right_path, "Right image, same size")->required();
  sub->add_option("--max-disparity", opt->max_disparity, "Largest disparity searched (pixels)")->required();
  sub->add_option("--min-disparity", opt->min_disparity, "Smallest disparity searched (pixels)")
      ->capture_default_str();
  sub->add_option("--out", opt->out_path, "Disparity image to write (8-bit, d x scale)")->required();
  sub->add_option("--scale", opt->scale, "Grey levels per pixel of disparity")->required();
  sub->add_option("--occlusion-cost", opt->occlusion_cost, "Cost of one unmatched pixel (RGB sum)")
      ->capture_default_str();
  sub->add_option("--truncation", opt->truncation, "Truncation of the matching cost (RGB sum)")
      ->capture_default_str();
  sub->add_flag("--no-fill", opt->no_fill, "Write 0 at occluded pixels instead of filling them");
  return {sub, [opt] { return runStereo(*opt); }};
}

}  // namespace vigil::app
