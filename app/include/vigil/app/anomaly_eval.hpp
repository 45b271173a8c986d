#pragma once
// Evaluation of an anomaly method on a dataset (paper §6, Fig. 10;
// docs/algorithms.md §8; formats in docs/datasets.md): per image, false
// positives and false negatives divided by the number of anomalous truth
// pixels (truth 128 = ignore, counts for neither); per environment, mean and
// spread. Images whose truth has no anomalous pixel are reported with their
// raw fp and left out of the normalised means.
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "vigil/dsp/anomaly_factory.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

struct DatasetPair {
  std::string id;  // the file stem
  std::string environment;
  std::filesystem::path ref, live, truth;
  // ref2/<id>.png when the dataset has it: the other reference that
  // brackets the robot's position (docs/datasets.md); empty otherwise.
  std::filesystem::path ref2;
};

// Pairs joined by stem; a missing or differently sized file is an error that
// names it. Environment from meta.json ("images": {id: {"environment": ..}})
// when present, else "all". ref2/ is optional, and so is each file in it.
Expected<std::vector<DatasetPair>> listDataset(const std::filesystem::path& dir);

struct PixelErrors {
  long long truth_pixels = 0;  // 255 in the truth
  long long fp = 0;            // marked, truth 0
  long long fn = 0;            // not marked, truth 255
};
// mask: 0 / non-zero; truth: 0 normal, 255 anomalous, 128 ignore (any other
// value: > 128 anomalous, < 128 normal).
PixelErrors countErrors(const cv::Mat& mask, const cv::Mat& truth);

// Runs the method on every pair (detectBracketed where the pair has a
// ref2); the JSON of docs/datasets.md "Evaluation result".
Expected<nlohmann::json> evaluateDataset(const std::filesystem::path& dir, const std::string& method,
                                         const dsp::AnomalyDetectorParams& params = {});

// The paper's Fig. 10: per environment, bars of mean FP and FN (normalised)
// per method with the spread (standard deviation) as whiskers.
Expected<void> writeEvaluationPlot(const std::filesystem::path& png,
                                   const std::vector<nlohmann::json>& results);

}  // namespace vigil::app
