// vigil anomaly-eval: the paper's evaluation (§6, Fig. 10) on datasets
// exported from the simulated worlds, for every anomaly method, plus the
// lighting-change sets that our `robust` method is for. `make anomaly-eval`
// runs it in full.
//
//   vigil anomaly-eval --out DIR [--worlds lab,corridor,office] [--seeds 3]
//                      [--methods diff,sparse,dense,robust] [--config F] [--reuse-datasets]
//
// Per world: seeds 1..N patrol with the suitcase and the person in normal
// lighting (the paper's setting); then, with fixed exposure so that the
// change reaches the images, a dim patrol and a lamp-off patrol without
// anomalies (false alarms) and a dim patrol with them (recall). Exported
// every 25 cm, merged into DIR/datasets/<set>, evaluated into
// DIR/eval/<set>-<method>.json; the table is DIR/anomaly-eval.md, the
// Fig. 10 bar chart DIR/fig10.png.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "vigil/app/anomaly_config.hpp"
#include "vigil/app/anomaly_eval.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/sim_run.hpp"

namespace vigil::app {

namespace {

namespace fs = std::filesystem;

constexpr const char* kName = "anomaly-eval";

struct AnomalyEvalOptions {
  std::string out;
  std::string worlds = "lab,corridor,office";
  int seeds = 3;
  std::string methods = "diff,sparse,dense,robust";
  std::string config;
  bool reuse = false;
};

struct Run {
  std::string set;  // dataset it goes into
  std::uint64_t seed;
  bool anomalies;
  double light_gain;
  bool lamp_off;
};

std::vector<std::string> splitList(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream list(text);
  for (std::string item; std::getline(list, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

// Copies a run's dataset into the set's folder (stems name the run, so they
// do not collide) and merges its meta.json entries.
Expected<void> mergeInto(const fs::path& from, const fs::path& to, nlohmann::json& meta) {
  std::error_code ec;
  for (const char* sub : {"ref", "ref2", "live", "truth"}) {
    fs::create_directories(to / sub, ec);
    if (ec) return makeError("cannot create " + (to / sub).string() + ": " + ec.message());
    for (const auto& f : fs::directory_iterator(from / sub, ec)) {
      fs::copy_file(f.path(), to / sub / f.path().filename(), fs::copy_options::overwrite_existing, ec);
      if (ec) return makeError("cannot copy " + f.path().string() + ": " + ec.message());
    }
    if (ec) return makeError("cannot read " + (from / sub).string() + ": " + ec.message());
  }
  std::ifstream in(from / "meta.json");
  nlohmann::json run_meta = nlohmann::json::parse(in, nullptr, false);
  if (run_meta.is_discarded()) return makeError((from / "meta.json").string() + ": not JSON");
  for (const auto& [id, entry] : run_meta["images"].items()) meta["images"][id] = entry;
  return {};
}

int countAnomalyFree(const nlohmann::json& result, const std::string& env) {
  int n = 0;
  for (const auto& img : result["images"])
    if (img["truth_pixels"].get<long long>() == 0 && (env == "all" || img["environment"] == env)) ++n;
  return n;
}

int runAnomalyEval(const AnomalyEvalOptions& opt) {
  if (opt.seeds < 1 || opt.seeds > 20) return badInput(kName, "--seeds must be in 1..20");
  const std::vector<std::string> worlds = splitList(opt.worlds);
  const std::vector<std::string> methods = splitList(opt.methods);
  if (worlds.empty()) return badInput(kName, "--worlds names no world");
  if (methods.empty()) return badInput(kName, "--methods names no method");
  AnomalyTaskParams params;
  if (!opt.config.empty()) {
    auto loaded = loadAnomalyConfig(opt.config);
    if (!loaded) return badInput(kName, loaded.error().message);
    params = *loaded;
  }
  for (const std::string& m : methods)
    if (auto d = dsp::makeAnomalyDetector(m, params.detector); !d) return badInput(kName, d.error().message);
  const fs::path out(opt.out);

  // ---- Datasets.
  std::vector<std::string> sets;
  std::vector<std::pair<std::string, fs::path>> exported;  // set, the run's dataset folder
  for (const std::string& w : worlds) {
    std::vector<Run> runs;
    for (int s = 1; s <= opt.seeds; ++s)
      runs.push_back({"normal", static_cast<std::uint64_t>(s), true, 1.0, false});
    runs.push_back({w + "-dim", 101, false, 0.6, false});
    runs.push_back({w + "-lamp-off", 102, false, 1.0, true});
    runs.push_back({w + "-dim-anomalies", 103, true, 0.6, false});
    for (const Run& r : runs) {
      if (std::find(sets.begin(), sets.end(), r.set) == sets.end()) sets.push_back(r.set);
      const fs::path run_dir = out / "runs" / (w + "-" + std::to_string(r.seed));
      exported.emplace_back(r.set, run_dir / "dataset");
      if (opt.reuse && fs::exists(run_dir / "dataset" / "meta.json")) continue;
      SimOptions sim;
      sim.world_file = resolveWorld(w);
      sim.seed = r.seed;
      sim.out_dir = run_dir;
      sim.suitcase = sim.person = r.anomalies;
      sim.light_gain = r.light_gain;
      sim.lamp_off = r.lamp_off;
      sim.auto_gain = r.light_gain == 1.0 && !r.lamp_off;  // with auto gain a global change mostly vanishes
      sim.export_dataset = true;
      // The exported images do not depend on the detector in the loop
      // (only the alarms would): the cheapest one runs.
      sim.anomaly_method = "diff";
      auto result = runSimulation(sim);
      if (!result) return badInput(kName, result.error().message);
      std::cerr << w << " seed " << r.seed << " (" << r.set
                << "): " << result->metrics["dataset"]["images"].get<int>() << " images, "
                << result->metrics["dataset"]["images_with_anomaly"].get<int>() << " with anomalies\n";
    }
  }
  // Merged afresh: every set folder is rebuilt from the runs.
  std::error_code ec;
  fs::remove_all(out / "datasets", ec);
  std::map<std::string, nlohmann::json> metas;
  for (const auto& [set, run_dir] : exported)
    if (auto m = mergeInto(run_dir, out / "datasets" / set, metas[set]); !m)
      return badInput(kName, m.error().message);
  for (const auto& [set, meta] : metas)
    std::ofstream(out / "datasets" / set / "meta.json") << meta.dump(1) << '\n';

  // ---- Evaluation.
  std::map<std::string, std::map<std::string, nlohmann::json>> results;  // set -> method -> result
  fs::create_directories(out / "eval");
  for (const std::string& set : sets)
    for (const std::string& m : methods) {
      auto r = evaluateDataset(out / "datasets" / set, m, params.detector);
      if (!r) return badInput(kName, r.error().message);
      std::ofstream(out / "eval" / (set + "-" + m + ".json")) << r->dump(1) << '\n';
      results[set][m] = *r;
      std::cerr << "evaluated " << m << " on " << set << "\n";
    }

  // ---- Table and figure.
  std::ostringstream md;
  md << "# Anomaly detection on the simulated worlds (paper §6, Fig. 10)\n\n"
     << "Per image: false positives and false negatives divided by the truth's anomalous pixels (objects "
        "smaller than 30 px and a 1 px band around each object are 'ignore'); mean ± standard deviation over "
        "the images with anomalies. False-alarm images: anomaly-free images with any pixel flagged.\n\n"
     << "## Normal lighting, suitcase and person (" << opt.seeds << " patrols per world)\n\n"
     << "| environment | method | images | FP | FN | total | false-alarm images "
        "|\n|---|---|---|---|---|---|---|\n";
  auto row = [&](const nlohmann::json& r, const std::string& env, const std::string& label) {
    const auto& s = r["summary"][env];
    char line[400];
    std::snprintf(line, sizeof line, "| %s | %s | %d | %.3f ± %.3f | %.3f ± %.3f | **%.3f** | %d / %d |\n",
                  label.c_str(), r["method"].get<std::string>().c_str(), s["n"].get<int>(),
                  s["fp_norm_mean"].get<double>(), s["fp_norm_sd"].get<double>(),
                  s["fn_norm_mean"].get<double>(), s["fn_norm_sd"].get<double>(),
                  s["total_norm_mean"].get<double>(), s["false_alarm_images"].get<int>(),
                  countAnomalyFree(r, env));
    md << line;
  };
  std::vector<nlohmann::json> fig;
  for (const std::string& m : methods) fig.push_back(results["normal"][m]);
  for (const std::string& w : worlds)
    for (const std::string& m : methods)
      if (results["normal"][m]["summary"].contains(w)) row(results["normal"][m], w, w);
  md << "\n## Changed lighting since teaching (fixed exposure)\n\n"
     << "| set | method | images with anomalies | FP | FN | total | false-alarm images |\n"
        "|---|---|---|---|---|---|---|\n";
  for (const std::string& set : sets) {
    if (set == "normal") continue;
    for (const std::string& m : methods) {
      const nlohmann::json& r = results[set][m];
      const auto& s = r["summary"]["all"];
      char line[400];
      const int n = s["n"].get<int>();
      if (n > 0)
        std::snprintf(line, sizeof line, "| %s | %s | %d | %.3f | %.3f | **%.3f** | %d / %d |\n", set.c_str(),
                      m.c_str(), n, s["fp_norm_mean"].get<double>(), s["fn_norm_mean"].get<double>(),
                      s["total_norm_mean"].get<double>(), s["false_alarm_images"].get<int>(),
                      countAnomalyFree(r, "all"));
      else
        std::snprintf(line, sizeof line, "| %s | %s | 0 | | | | **%d / %d** |\n", set.c_str(), m.c_str(),
                      s["false_alarm_images"].get<int>(), countAnomalyFree(r, "all"));
      md << line;
    }
  }
  if (auto w = writeEvaluationPlot(out / "fig10.png", fig); !w) return badInput(kName, w.error().message);
  md << "\nFig. 10: `fig10.png`. Reproduce: `make anomaly-eval` (or `vigil anomaly-eval --out DIR`).\n";
  std::ofstream(out / "anomaly-eval.md") << md.str();
  std::cout << md.str();
  return kExitOk;
}

}  // namespace

Command addAnomalyEvalCommand(CLI::App& app) {
  auto opt = std::make_shared<AnomalyEvalOptions>();
  auto* sub =
      app.add_subcommand(kName, "Fig. 10 table: every anomaly method on datasets from the simulated worlds");
  sub->add_option("--out", opt->out, "Output folder (runs, datasets, eval, anomaly-eval.md, fig10.png)")
      ->required();
  sub->add_option("--worlds", opt->worlds, "Comma-separated worlds")->capture_default_str();
  sub->add_option("--seeds", opt->seeds, "Patrols with anomalies per world, seeds 1..N")
      ->capture_default_str();
  sub->add_option("--methods", opt->methods, "Comma-separated methods")->capture_default_str();
  sub->add_option("--config", opt->config, "Anomaly detection file (thresholds)");
  sub->add_flag("--reuse-datasets", opt->reuse, "Keep runs already exported in OUT/runs");
  return {sub, [opt] { return runAnomalyEval(*opt); }};
}

}  // namespace vigil::app
