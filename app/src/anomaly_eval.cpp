#include "vigil/app/anomaly_eval.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vigil/app/image_io.hpp"

namespace vigil::app {

namespace fs = std::filesystem;

namespace {

// Stems of the PNG files in one sub-folder.
std::set<std::string> stems(const fs::path& dir) {
  std::set<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().extension() == ".png") out.insert(e.path().stem().string());
  return out;
}

struct Stats {
  double mean = 0.0;
  double sd = 0.0;
};

Stats stats(const std::vector<double>& v) {
  Stats s;
  if (v.empty()) return s;
  for (double x : v) s.mean += x / static_cast<double>(v.size());
  for (double x : v) s.sd += (x - s.mean) * (x - s.mean) / static_cast<double>(v.size());
  s.sd = std::sqrt(s.sd);
  return s;
}

}  // namespace

Expected<std::vector<DatasetPair>> listDataset(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return makeError("no such dataset folder: " + dir.string());
  for (const char* sub : {"ref", "live", "truth"})
    if (!fs::is_directory(dir / sub, ec)) return makeError("dataset " + dir.string() + " has no " + sub + "/ folder");
  const auto refs = stems(dir / "ref");
  const auto lives = stems(dir / "live");
  const auto truths = stems(dir / "truth");
  std::set<std::string> all = refs;
  all.insert(lives.begin(), lives.end());
  all.insert(truths.begin(), truths.end());
  if (all.empty()) return makeError("dataset " + dir.string() + " holds no images");
  nlohmann::json meta;
  if (fs::exists(dir / "meta.json")) {
    try {
      std::ifstream in(dir / "meta.json");
      meta = nlohmann::json::parse(in);
    } catch (const std::exception& e) {
      return makeError((dir / "meta.json").string() + ": " + e.what());
    }
  }
  std::vector<DatasetPair> pairs;
  for (const std::string& id : all) {
    for (const auto& [sub, set] : {std::pair<const char*, const std::set<std::string>*>{"ref", &refs},
                                   {"live", &lives}, {"truth", &truths}})
      if (set->count(id) == 0) return makeError("missing " + (dir / sub / (id + ".png")).string());
    DatasetPair p{id, "all", dir / "ref" / (id + ".png"), dir / "live" / (id + ".png"), dir / "truth" / (id + ".png"),
                  {}};
    if (fs::is_regular_file(dir / "ref2" / (id + ".png"), ec)) p.ref2 = dir / "ref2" / (id + ".png");
    if (meta.contains("images") && meta["images"].contains(id) && meta["images"][id].contains("environment"))
      p.environment = meta["images"][id]["environment"].get<std::string>();
    pairs.push_back(std::move(p));
  }
  return pairs;
}

PixelErrors countErrors(const cv::Mat& mask, const cv::Mat& truth) {
  CV_Assert(mask.size() == truth.size() && mask.type() == CV_8UC1 && truth.type() == CV_8UC1);
  PixelErrors e;
  for (int y = 0; y < mask.rows; ++y) {
    const auto* m = mask.ptr<std::uint8_t>(y);
    const auto* t = truth.ptr<std::uint8_t>(y);
    for (int x = 0; x < mask.cols; ++x) {
      if (t[x] == 128) continue;  // ignore
      const bool anomalous = t[x] > 128;
      const bool marked = m[x] != 0;
      e.truth_pixels += anomalous ? 1 : 0;
      e.fp += (marked && !anomalous) ? 1 : 0;
      e.fn += (!marked && anomalous) ? 1 : 0;
    }
  }
  return e;
}

Expected<nlohmann::json> evaluateDataset(const fs::path& dir, const std::string& method,
                                         const dsp::AnomalyDetectorParams& params) {
  auto pairs = listDataset(dir);
  if (!pairs) return makeError(pairs.error().message);
  auto detector = dsp::makeAnomalyDetector(method, params);
  if (!detector) return makeError(detector.error().message);
  nlohmann::json out;
  out["method"] = method;
  out["images"] = nlohmann::json::array();
  std::map<std::string, std::vector<double>> fp_norm, fn_norm;
  std::map<std::string, int> false_alarm_images;
  cv::Mat mask;
  for (const DatasetPair& p : *pairs) {
    auto ref = readImage(p.ref, cv::IMREAD_COLOR);
    if (!ref) return makeError(ref.error().message);
    auto live = readImage(p.live, cv::IMREAD_COLOR);
    if (!live) return makeError(live.error().message);
    auto truth = readImage(p.truth, cv::IMREAD_GRAYSCALE);  // palette or 1-bit PNGs read as grey
    if (!truth) return makeError(truth.error().message);
    if (ref->size() != live->size()) return makeError(p.live.string() + " is " + sizeText(*live) + ", its reference " + sizeText(*ref));
    if (truth->size() != live->size()) return makeError(p.truth.string() + " is " + sizeText(*truth) + ", the images " + sizeText(*live));
    cv::Mat ref2;
    if (!p.ref2.empty()) {
      auto r2 = readImage(p.ref2, cv::IMREAD_COLOR);
      if (!r2) return makeError(r2.error().message);
      if (r2->size() != live->size())
        return makeError(p.ref2.string() + " is " + sizeText(*r2) + ", the images " + sizeText(*live));
      ref2 = std::move(*r2);
    }
    const auto t0 = std::chrono::steady_clock::now();
    if (ref2.empty())
      (*detector)->detect(*live, *ref, mask);
    else
      (*detector)->detectBracketed(*live, *ref, ref2, mask);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const PixelErrors e = countErrors(mask, *truth);
    nlohmann::json img{{"id", p.id}, {"environment", p.environment}, {"truth_pixels", e.truth_pixels},
                       {"fp", e.fp},  {"fn", e.fn},                   {"ms", ms}};
    for (const std::string& env : {p.environment, std::string("all")}) {
      if (e.truth_pixels > 0) {
        fp_norm[env].push_back(static_cast<double>(e.fp) / static_cast<double>(e.truth_pixels));
        fn_norm[env].push_back(static_cast<double>(e.fn) / static_cast<double>(e.truth_pixels));
      } else {
        fp_norm[env];  // the environment appears even without anomalous images
        if (e.fp > 0) ++false_alarm_images[env];
      }
      if (p.environment == "all") break;
    }
    if (e.truth_pixels > 0) {
      img["fp_norm"] = static_cast<double>(e.fp) / static_cast<double>(e.truth_pixels);
      img["fn_norm"] = static_cast<double>(e.fn) / static_cast<double>(e.truth_pixels);
    }
    out["images"].push_back(img);
  }
  for (const auto& [env, fps] : fp_norm) {
    const Stats fp = stats(fps);
    const Stats fn = stats(fn_norm[env]);
    nlohmann::json& s = out["summary"][env];
    s["n"] = fps.size();
    s["fp_norm_mean"] = fp.mean;
    s["fn_norm_mean"] = fn.mean;
    s["total_norm_mean"] = fp.mean + fn.mean;
    s["fp_norm_sd"] = fp.sd;
    s["fn_norm_sd"] = fn.sd;
    s["false_alarm_images"] = false_alarm_images[env];
  }
  return out;
}

Expected<void> writeEvaluationPlot(const fs::path& png, const std::vector<nlohmann::json>& results) {
  if (results.empty()) return makeError("evaluation plot: no results");
  std::vector<std::string> envs;
  for (const auto& r : results)
    for (const auto& [env, s] : r["summary"].items())
      if (env != "all" && std::find(envs.begin(), envs.end(), env) == envs.end()) envs.push_back(env);
  if (envs.empty()) envs.push_back("all");
  double top = 0.1;
  for (const auto& r : results)
    for (const std::string& env : envs)
      if (r["summary"].contains(env))
        top = std::max({top, r["summary"][env]["fp_norm_mean"].get<double>() + r["summary"][env]["fp_norm_sd"].get<double>(),
                        r["summary"][env]["fn_norm_mean"].get<double>() + r["summary"][env]["fn_norm_sd"].get<double>()});
  const int group_w = 60 * static_cast<int>(results.size()) + 40;
  const int w = 80 + group_w * static_cast<int>(envs.size());
  const int h = 360;
  const int y0 = h - 60;
  const int plot_h = h - 110;
  cv::Mat img(h, std::max(w, 560), CV_8UC3, cv::Scalar::all(255));
  auto yOf = [&](double v) { return y0 - static_cast<int>(std::lround(std::clamp(v, 0.0, top) / top * plot_h)); };
  cv::line(img, {60, y0}, {img.cols - 10, y0}, cv::Scalar::all(0), 1);
  cv::line(img, {60, y0}, {60, y0 - plot_h}, cv::Scalar::all(0), 1);
  for (int i = 0; i <= 4; ++i) {
    const double v = top * i / 4.0;
    cv::line(img, {56, yOf(v)}, {60, yOf(v)}, cv::Scalar::all(0), 1);
    cv::putText(img, cv::format("%.2f", v), {8, yOf(v) + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar::all(0), 1,
                cv::LINE_AA);
  }
  const cv::Scalar fp_colour(60, 60, 220), fn_colour(220, 120, 40);
  for (std::size_t e = 0; e < envs.size(); ++e) {
    const int gx = 80 + static_cast<int>(e) * group_w;
    cv::putText(img, envs[e], {gx, y0 + 40}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar::all(0), 1, cv::LINE_AA);
    for (std::size_t m = 0; m < results.size(); ++m) {
      const auto& r = results[m];
      const int x = gx + static_cast<int>(m) * 60;
      cv::putText(img, r["method"].get<std::string>(), {x, y0 + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
                  cv::Scalar::all(60), 1, cv::LINE_AA);
      if (!r["summary"].contains(envs[e])) continue;
      const auto& s = r["summary"][envs[e]];
      const double fp = s["fp_norm_mean"].get<double>(), fn = s["fn_norm_mean"].get<double>();
      const double fp_sd = s["fp_norm_sd"].get<double>(), fn_sd = s["fn_norm_sd"].get<double>();
      cv::rectangle(img, {x, yOf(fp)}, {x + 22, y0}, fp_colour, cv::FILLED);
      cv::rectangle(img, {x + 24, yOf(fn)}, {x + 46, y0}, fn_colour, cv::FILLED);
      cv::line(img, {x + 11, yOf(fp - fp_sd)}, {x + 11, yOf(fp + fp_sd)}, cv::Scalar::all(0), 1);
      cv::line(img, {x + 35, yOf(fn - fn_sd)}, {x + 35, yOf(fn + fn_sd)}, cv::Scalar::all(0), 1);
    }
  }
  cv::rectangle(img, {70, 14}, {84, 28}, fp_colour, cv::FILLED);
  cv::putText(img, "false positives / truth pixels", {90, 26}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar::all(0), 1,
              cv::LINE_AA);
  cv::rectangle(img, {330, 14}, {344, 28}, fn_colour, cv::FILLED);
  cv::putText(img, "false negatives", {350, 26}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar::all(0), 1, cv::LINE_AA);
  return writeImage(png, img);
}

}  // namespace vigil::app
