#pragma once
// Builds an anomaly detector by method name (configuration and CLI:
// "diff", "sparse", "dense", "robust").
#include <memory>
#include <span>
#include <string_view>

#include "vigil/dsp/anomaly_dense.hpp"
#include "vigil/dsp/anomaly_detector.hpp"
#include "vigil/dsp/anomaly_diff.hpp"
#include "vigil/dsp/anomaly_robust.hpp"
#include "vigil/dsp/anomaly_sparse.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::dsp {

// Parameters of every method; each factory reads its own member.
struct AnomalyDetectorParams {
  DiffParams diff;
  SparseLkParams sparse;
  DenseAnomalyParams dense;
  RobustAnomalyParams robust;
  // Passed to setMaxDisparity when > 0 (0 keeps each method's default).
  int max_disparity_px = 0;
};

// The registered method names, in registration order.
std::span<const std::string_view> anomalyMethods();

// Error (naming the method and the known ones) for an unknown method.
Expected<std::unique_ptr<AnomalyDetector>> makeAnomalyDetector(std::string_view method,
                                                               const AnomalyDetectorParams& params = {});

}  // namespace vigil::dsp
