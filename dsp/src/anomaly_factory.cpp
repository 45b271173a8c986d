#include "vigil/dsp/anomaly_factory.hpp"

#include <array>
#include <string>
#include <utility>

namespace vigil::dsp {

namespace {

using Maker = Expected<std::unique_ptr<AnomalyDetector>> (*)(const AnomalyDetectorParams&);

struct Method {
  std::string_view name;
  Maker make;
};

// The registry: one line per method.
constexpr std::array kMethods{
    Method{"diff",
           [](const AnomalyDetectorParams& p) -> Expected<std::unique_ptr<AnomalyDetector>> {
             return std::unique_ptr<AnomalyDetector>(std::make_unique<DiffDetector>(p.diff));
           }},
    Method{"sparse",
           [](const AnomalyDetectorParams& p) -> Expected<std::unique_ptr<AnomalyDetector>> {
             return std::unique_ptr<AnomalyDetector>(std::make_unique<SparseLkDetector>(p.sparse));
           }},
    Method{"dense",
           [](const AnomalyDetectorParams& p) -> Expected<std::unique_ptr<AnomalyDetector>> {
             auto d = DenseStereoDetector::create(p.dense);
             if (!d) return makeError("dense: " + d.error().message);
             return std::unique_ptr<AnomalyDetector>(std::make_unique<DenseStereoDetector>(std::move(*d)));
           }},
    Method{"robust",
           [](const AnomalyDetectorParams& p) -> Expected<std::unique_ptr<AnomalyDetector>> {
             auto d = RobustStereoDetector::create(p.robust);
             if (!d) return makeError("robust: " + d.error().message);
             return std::unique_ptr<AnomalyDetector>(std::make_unique<RobustStereoDetector>(std::move(*d)));
           }},
};

constexpr auto kNames = [] {
  std::array<std::string_view, kMethods.size()> names{};
  for (std::size_t i = 0; i < kMethods.size(); ++i) names[i] = kMethods[i].name;
  return names;
}();

}  // namespace

std::span<const std::string_view> anomalyMethods() {
  return kNames;
}

Expected<std::unique_ptr<AnomalyDetector>> makeAnomalyDetector(std::string_view method,
                                                               const AnomalyDetectorParams& params) {
  for (const Method& m : kMethods) {
    if (m.name != method) continue;
    auto detector = m.make(params);
    if (!detector) return detector;
    if (params.max_disparity_px > 0) (*detector)->setMaxDisparity(params.max_disparity_px);
    return detector;
  }
  std::string known;
  for (const std::string_view name : kNames) {
    if (!known.empty()) known += ", ";
    known += name;
  }
  return makeError("unknown anomaly method '" + std::string(method) + "' (known: " + known + ")");
}

}  // namespace vigil::dsp
