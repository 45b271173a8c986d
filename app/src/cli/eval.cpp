// vigil eval: an anomaly method on a dataset (paper §6, Fig. 10).
//
//   vigil eval --dataset DIR --method M --json OUT [--plot OUT.png]
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include "vigil/app/anomaly_config.hpp"
#include "vigil/app/anomaly_eval.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/image_io.hpp"
#include "vigil/app/sim_plots.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "eval";

struct EvalCliOptions {
  std::string dataset;
  std::string method;
  std::string json_path;
  std::string plot_path;
  std::string config_path;
};

int runEvalCli(const EvalCliOptions& opt) {
  dsp::AnomalyDetectorParams params;
  if (!opt.config_path.empty()) {
    auto loaded = loadAnomalyConfig(opt.config_path);
    if (!loaded) return badInput(kName, loaded.error().message);
    params = loaded->detector;
  }
  // The outputs before the evaluation (a minute on a large dataset): a bad
  // path costs one line, not the run.
  if (auto ok = checkOutputFile(opt.json_path); !ok) return badInput(kName, ok.error().message);
  if (!opt.plot_path.empty())
    if (auto ok = checkPlotFile(opt.plot_path); !ok) return badInput(kName, ok.error().message);
  auto result = evaluateDataset(opt.dataset, opt.method, params);
  if (!result) return badInput(kName, result.error().message);
  std::ofstream out(opt.json_path);
  out << result->dump(2) << "\n";
  if (!out) return badInput(kName, "cannot write " + opt.json_path);
  if (!opt.plot_path.empty())
    if (auto w = writeEvaluationPlot(opt.plot_path, {*result}); !w) return badInput(kName, w.error().message);
  for (const auto& [env, s] : (*result)["summary"].items())
    std::cout << opt.method << " " << env << ": n " << s["n"] << ", FP " << s["fp_norm_mean"].get<double>()
              << ", FN " << s["fn_norm_mean"].get<double>() << ", total "
              << s["total_norm_mean"].get<double>() << ", false-alarm images " << s["false_alarm_images"]
              << "\n";
  return kExitOk;
}

}  // namespace

Command addEvalCommand(CLI::App& app) {
  auto opt = std::make_shared<EvalCliOptions>();
  auto* sub =
      app.add_subcommand(kName, "Evaluate an anomaly method on a dataset (false positives / negatives)");
  sub->add_option("--dataset", opt->dataset, "Dataset folder: ref/, live/, truth/, optional meta.json")
      ->required();
  sub->add_option("--method", opt->method, "diff | sparse | dense | robust")->required();
  sub->add_option("--json", opt->json_path, "Result JSON")->required();
  sub->add_option("--plot", opt->plot_path, "Bar chart PNG (paper Fig. 10)");
  sub->add_option("--config", opt->config_path, "Anomaly detection file (thresholds; default: built in)");
  return {sub, [opt] { return runEvalCli(*opt); }};
}

}  // namespace vigil::app
