// vigil detect: anomaly detection on one (reference, live) pair (paper §4).
//
//   vigil detect --ref R --live L --method diff|sparse|dense|robust [--ref2 R2]
//                [--max-disparity D] [--no-wrap] --out MASK.png [--overlay OUT.png]
//
// MASK: 0 / 255, the live image's size. D bounds the horizontal
// correspondence search of the methods that have one (default: the
// method's own, from its parameters). R2: the other reference that brackets
// the robot's position, aligned as R; methods that use it (robust) flag only
// what differs from both. --no-wrap: the images are not 360-degree
// panoramas (an ordinary stereo pair): robust matches no pixel across the
// left and right borders.
#include <iostream>
#include <memory>
#include <string>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/app/anomaly_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/image_io.hpp"
#include "vigil/dsp/anomaly_factory.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "detect";

struct DetectOptions {
  std::string ref_path;
  std::string live_path;
  std::string ref2_path;
  std::string method;
  std::string out_path;
  std::string overlay_path;
  int max_disparity = 0;
  CLI::Option* max_disparity_opt = nullptr;
  std::string config_path;
  bool no_wrap = false;
};

int runDetect(const DetectOptions& opt) {
  dsp::AnomalyDetectorParams params;
  if (!opt.config_path.empty()) {
    auto loaded = loadAnomalyConfig(opt.config_path);
    if (!loaded) return badInput(kName, loaded.error().message);
    params = loaded->detector;
  }
  if (opt.max_disparity_opt->count() > 0) {
    if (opt.max_disparity < 1 || opt.max_disparity > 128)
      return badInput(kName, "--max-disparity must be in 1..128, got " + std::to_string(opt.max_disparity));
    params.max_disparity_px = opt.max_disparity;
  }
  if (opt.no_wrap) params.robust.azimuth_wrap = false;
  auto detector = dsp::makeAnomalyDetector(opt.method, params);
  if (!detector) return badInput(kName, detector.error().message);
  auto pair = readImagePair(opt.ref_path, opt.live_path, cv::IMREAD_COLOR);
  if (!pair) return badInput(kName, pair.error().message);
  const cv::Mat& ref = pair->first;
  const cv::Mat& live = pair->second;
  if (opt.out_path.empty()) return badInput(kName, "--out is required");
  cv::Mat ref2;
  if (!opt.ref2_path.empty()) {
    auto r2 = readImage(opt.ref2_path, cv::IMREAD_COLOR);
    if (!r2) return badInput(kName, "--ref2: " + r2.error().message);
    if (r2->size() != live.size())
      return badInput(
          kName, "--ref2 " + opt.ref2_path + " is " + sizeText(*r2) + ", the live image " + sizeText(live));
    ref2 = std::move(*r2);
  }
  cv::Mat mask;
  if (ref2.empty())
    (*detector)->detect(live, ref, mask);
  else
    (*detector)->detectBracketed(live, ref, ref2, mask);
  if (auto w = writeImage(opt.out_path, mask); !w) return badInput(kName, w.error().message);
  if (!opt.overlay_path.empty()) {
    // The live image with the anomalous pixels tinted red, the reference below.
    cv::Mat overlay = live.clone();
    overlay.setTo(cv::Scalar(0, 0, 255), mask);
    cv::addWeighted(live, 0.5, overlay, 0.5, 0.0, overlay);
    cv::Mat sheet;
    cv::vconcat(overlay, ref, sheet);
    if (auto w = writeImage(opt.overlay_path, sheet); !w) return badInput(kName, w.error().message);
  }
  std::cout << opt.method << ": " << cv::countNonZero(mask) << " of " << mask.total()
            << " pixels anomalous\n";
  return kExitOk;
}

}  // namespace

Command addDetectCommand(CLI::App& app) {
  auto opt = std::make_shared<DetectOptions>();
  auto* sub = app.add_subcommand(kName, "Anomaly mask of a live panorama against its reference");
  sub->add_option("--ref", opt->ref_path, "Reference image")->required();
  sub->add_option("--live", opt->live_path, "Live image, same size")->required();
  sub->add_option("--method", opt->method, "diff | sparse | dense | robust")->required();
  sub->add_option("--ref2", opt->ref2_path, "The other bracketing reference, same size (robust uses it)");
  opt->max_disparity_opt = sub->add_option("--max-disparity", opt->max_disparity,
                                           "Horizontal search bound, pixels (default: the method's)");
  sub->add_flag("--no-wrap", opt->no_wrap,
                "The images are not 360-degree panoramas: no matching across their left and right borders");
  sub->add_option("--config", opt->config_path, "Anomaly detection file (thresholds; default: built in)");
  sub->add_option("--out", opt->out_path, "Mask PNG (0 / 255)")->required();
  sub->add_option("--overlay", opt->overlay_path, "Picture: live with the mask tinted, reference below");
  return {sub, [opt] { return runDetect(*opt); }};
}

}  // namespace vigil::app
