// vigil sim-eval: the closed-loop acceptance table (issue "simulated world"):
// every world x seed x case, as Markdown. `make sim-eval` runs it in full.
//
//   vigil sim-eval --out DIR [--worlds lab,corridor,office] [--seeds 10]
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "vigil/app/cli.hpp"
#include "vigil/app/sim_run.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "sim-eval";

struct EvalOptions {
  std::string out;
  std::string worlds = "lab,corridor,office";
  int seeds = 10;
};

struct Case {
  std::string name;
  dsp::ReferencePolicy policy;
  double odometry_scale;
  double light_gain;
  double along_limit_m;
};

struct Row {
  int runs = 0, completed = 0, converged = 0, passed = 0;
  double worst_convergence = 0, worst_lat_rms = 0, worst_lat_max = 0, worst_along = 0, worst_heading = 0;
  double mean_lat_rms = 0, mean_along = 0, min_realtime = 1e9;
};

int runEval(const EvalOptions& opt) {
  if (opt.seeds < 1 || opt.seeds > 100) return badInput(kName, "--seeds must be in 1..100");
  std::vector<std::string> worlds;
  std::stringstream list(opt.worlds);
  for (std::string w; std::getline(list, w, ',');)
    if (!w.empty()) worlds.push_back(w);
  if (worlds.empty()) return badInput(kName, "--worlds names no world");
  const std::vector<Case> cases{
      {"35 cm / 5 deg references", dsp::ReferencePolicy::kMaxSeparation, 1.0, 1.0, 0.05},
      {"7 cm references", dsp::ReferencePolicy::kFixedSpacing, 1.0, 1.0, 0.05},
      {"35 cm, odometry +3 %", dsp::ReferencePolicy::kMaxSeparation, 1.03, 1.0, 0.07},
      {"35 cm, dim lighting (gain 0.6, fixed exposure)", dsp::ReferencePolicy::kMaxSeparation, 1.0, 0.6,
       0.07},
  };
  std::ostringstream md;
  md << "# Closed-loop teach and repeat: " << opt.seeds << " seeds per world and case\n\n"
     << "Start offsets drawn from the seed (lateral up to 0.3 m, heading up to 10 deg). Pass: completed, "
        "converged within 6 m (corridor) / 10 m (lab, office), then lateral RMS <= 3 cm, max <= 10 cm, "
        "along-route RMS <= 5 cm (7 cm with 35 cm references and odometry or lighting changes), "
        "orientation RMS <= 2 deg. Worst = over the seeds.\n\n"
     << "| world | case | passed | completed | worst convergence (m) | lateral RMS mean / worst (cm) | "
        "worst lateral max (cm) | along RMS mean / worst (cm) | worst orientation RMS (deg) | slowest x real "
        "time |\n"
     << "|---|---|---|---|---|---|---|---|---|---|\n";
  int failures = 0;
  for (const std::string& w : worlds) {
    const double convergence_limit = w == "corridor" ? 6.0 : 10.0;
    for (const Case& c : cases) {
      Row row;
      for (int seed = 1; seed <= opt.seeds; ++seed) {
        SimOptions sim;
        sim.world_file = resolveWorld(w);
        sim.seed = static_cast<std::uint64_t>(seed);
        sim.out_dir =
            std::filesystem::path(opt.out) / w / (std::to_string(&c - cases.data())) / std::to_string(seed);
        sim.reference_policy = c.policy;
        sim.anomaly_method.clear();  // the route-following table
        sim.patrol_odometry_scale = c.odometry_scale;
        sim.light_gain = c.light_gain;
        sim.auto_gain = c.light_gain == 1.0;  // a lighting change with fixed exposure: the hard case
        auto r = runSimulation(sim);
        if (!r) return badInput(kName, r.error().message);
        ++row.runs;
        row.completed += r->completed ? 1 : 0;
        const bool conv = r->convergence_m.has_value();
        row.converged += conv ? 1 : 0;
        const bool pass = r->completed && conv && *r->convergence_m <= convergence_limit &&
                          r->lateral_rms_m <= 0.03 && r->lateral_max_m <= 0.10 &&
                          r->along_route_rms_m <= c.along_limit_m && r->heading_rms_deg <= 2.0;
        row.passed += pass ? 1 : 0;
        if (conv) row.worst_convergence = std::max(row.worst_convergence, *r->convergence_m);
        row.worst_lat_rms = std::max(row.worst_lat_rms, r->lateral_rms_m);
        row.worst_lat_max = std::max(row.worst_lat_max, r->lateral_max_m);
        row.worst_along = std::max(row.worst_along, r->along_route_rms_m);
        row.worst_heading = std::max(row.worst_heading, r->heading_rms_deg);
        row.mean_lat_rms += r->lateral_rms_m / opt.seeds;
        row.mean_along += r->along_route_rms_m / opt.seeds;
        row.min_realtime = std::min(row.min_realtime, r->realtime_factor);
        std::cerr << w << " / " << c.name << " / seed " << seed << ": " << (pass ? "pass" : "FAIL") << "\n";
      }
      failures += row.runs - row.passed;
      char line[512];
      std::snprintf(line, sizeof line,
                    "| %s | %s | %d/%d | %d/%d | %.2f | %.2f / %.2f | %.2f | %.2f / %.2f | %.2f | %.1f |\n",
                    w.c_str(), c.name.c_str(), row.passed, row.runs, row.completed, row.runs,
                    row.worst_convergence, 100 * row.mean_lat_rms, 100 * row.worst_lat_rms,
                    100 * row.worst_lat_max, 100 * row.mean_along, 100 * row.worst_along, row.worst_heading,
                    row.min_realtime);
      md << line;
      std::cout << line << std::flush;
    }
  }
  md << "\nReproduce: `make sim-eval` (or `vigil sim-eval --out DIR --seeds N`).\n";
  const std::filesystem::path table = std::filesystem::path(opt.out) / "sim-eval.md";
  std::ofstream(table) << md.str();
  std::cout << "wrote " << table.string()
            << (failures > 0 ? " (" + std::to_string(failures) + " runs failed)" : "") << "\n";
  return failures == 0 ? kExitOk : kExitFailure;
}

}  // namespace

Command addSimEvalCommand(CLI::App& app) {
  auto opt = std::make_shared<EvalOptions>();
  auto* sub =
      app.add_subcommand(kName, "Closed-loop acceptance table over worlds, seeds and cases (Markdown)");
  sub->add_option("--out", opt->out, "Output folder (runs, and sim-eval.md)")->required();
  sub->add_option("--worlds", opt->worlds, "Comma-separated worlds")->capture_default_str();
  sub->add_option("--seeds", opt->seeds, "Seeds 1..N per world and case")->capture_default_str();
  return {sub, [opt] { return runEval(*opt); }};
}

}  // namespace vigil::app
