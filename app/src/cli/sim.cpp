// vigil sim: a whole teach-then-patrol in a simulated world.
//
//   vigil sim --world W --seed N --out DIR [--anomalies none|suitcase|person|all]
//             [--lighting none|dim|lamp-off] [--reference-spacing max|7cm]
//             [--odometry-scale S] [--lateral-offset M] [--heading-offset DEG]
//             [--anomaly-method dense|sparse|diff|robust|none]
//             [--base direct|arcos [--vel2]]  (arcos: the firmware drives the world's base
//             over the real serial protocol, PioneerBase -> pty -> ARCOS simulator)
#include <algorithm>
#include <iostream>
#include <memory>
#include <string>

#include "vigil/app/anomaly_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/sim_run.hpp"
#include "vigil/dsp/anomaly_factory.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "sim";

struct SimCliOptions {
  std::string world;
  std::uint64_t seed = 1;
  std::string out;
  std::string anomalies = "none";
  std::string lighting = "none";
  std::string spacing = "max";
  double odometry_scale = 1.0;
  CLI::Option* lateral = nullptr;
  CLI::Option* heading = nullptr;
  double lateral_m = 0.0;
  double heading_deg = 0.0;
  double rate_hz = 15.0;
  bool no_effects = false;
  bool fixed_exposure = false;
  bool export_dataset = false;
  bool record = false;
  std::string anomaly_method;
  std::string anomaly_config;
  std::string base_link = "direct";
  bool vel2 = false;
};

int runSim(const SimCliOptions& cli) {
  SimOptions opt;
  opt.world_file = resolveWorld(cli.world);
  opt.seed = cli.seed;
  opt.out_dir = cli.out;
  if (cli.anomalies == "suitcase" || cli.anomalies == "all") opt.suitcase = true;
  if (cli.anomalies == "person" || cli.anomalies == "all") opt.person = true;
  if (cli.anomalies != "none" && !opt.suitcase && !opt.person)
    return badInput(kName, "--anomalies must be none, suitcase, person or all, got " + cli.anomalies);
  if (cli.lighting == "dim") {
    opt.light_gain = 0.6;
  } else if (cli.lighting == "lamp-off") {
    opt.lamp_off = true;
  } else if (cli.lighting != "none") {
    return badInput(kName, "--lighting must be none, dim or lamp-off, got " + cli.lighting);
  }
  if (cli.spacing == "7cm") {
    opt.reference_policy = dsp::ReferencePolicy::kFixedSpacing;
  } else if (cli.spacing != "max") {
    return badInput(kName, "--reference-spacing must be max (35 cm / 5 deg) or 7cm, got " + cli.spacing);
  }
  if (!(cli.odometry_scale > 0.5 && cli.odometry_scale < 1.5))
    return badInput(kName, "--odometry-scale must be in (0.5, 1.5)");
  if (cli.lateral->count() > 0) opt.lateral_offset_m = cli.lateral_m;
  if (cli.heading->count() > 0) opt.heading_offset_deg = cli.heading_deg;
  opt.patrol_odometry_scale = cli.odometry_scale;
  opt.control_rate_hz = cli.rate_hz;
  opt.camera_effects = !cli.no_effects;
  opt.auto_gain = !cli.fixed_exposure;
  opt.export_dataset = cli.export_dataset;
  opt.record = cli.record;
  if (cli.base_link != "direct" && cli.base_link != "arcos")
    return badInput(kName, "--base must be direct or arcos, got " + cli.base_link);
  opt.base_link = cli.base_link;
  opt.pioneer.use_vel2 = cli.vel2;
  if (!cli.anomaly_config.empty()) {
    auto loaded = loadAnomalyConfig(cli.anomaly_config);
    if (!loaded) return badInput(kName, loaded.error().message);
    opt.anomaly_params = *loaded;
  }
  const std::string method = cli.anomaly_method.empty() ? opt.anomaly_params.method : cli.anomaly_method;
  if (method == "none") {
    opt.anomaly_method.clear();
  } else {
    const auto methods = dsp::anomalyMethods();
    if (std::find(methods.begin(), methods.end(), method) == methods.end())
      return badInput(kName, "--anomaly-method: unknown method '" + method + "'");
    opt.anomaly_method = method;
  }
  auto result = runSimulation(opt);
  if (!result) return badInput(kName, result.error().message);
  const auto& rf = result->metrics["route_following"];
  std::cout << "vigil sim: " << result->metrics["world"].get<std::string>() << ", seed " << cli.seed << ": "
            << (result->completed ? "completed" : "did NOT complete") << " the "
            << result->metrics["route_length_m"].get<double>() << " m route ("
            << result->metrics["references"].get<int>() << " references)\n";
  if (result->convergence_m)
    std::cout << "  converged after " << *result->convergence_m << " m; lateral RMS "
              << 100.0 * result->lateral_rms_m << " cm, max " << 100.0 * result->lateral_max_m
              << " cm; along-route RMS " << 100.0 * result->along_route_rms_m << " cm; orientation RMS "
              << result->heading_rms_deg << " deg\n";
  else
    std::cout << "  never converged (lateral max " << 100.0 * rf["lateral_max_m_all"].get<double>()
              << " cm)\n";
  std::cout << "  " << result->realtime_factor << "x real time; results in " << cli.out << "\n";
  if (result->metrics.contains("arcos")) {
    const auto& a = result->metrics["arcos"];
    std::cout << "  over ARCOS: " << a["sips"].get<std::uint64_t>() << " SIPs, "
              << a["controller_packets"].get<std::uint64_t>() << " packets to the controller, "
              << a["protocol_errors"].get<std::uint32_t>() << " protocol errors, "
              << a["link_timeouts"].get<std::uint32_t>() << " link timeouts\n";
  }
  if (!opt.anomaly_method.empty()) {
    std::cout << "  anomaly (" << opt.anomaly_method << "): " << result->alarms << " alarm(s)";
    if (opt.suitcase) std::cout << ", " << result->suitcase_alarms << " on the suitcase";
    if (opt.person) std::cout << ", " << result->person_alarms << " on the person";
    std::cout << ", " << result->false_alarms << " false";
    if (result->tracking_error_px)
      std::cout << "; tracking error (person) " << *result->tracking_error_px << " px";
    if (result->tracking_error_all_px)
      std::cout << ", (nearest object) " << *result->tracking_error_all_px << " px";
    if (result->person_lock_s)
      std::cout << "; person locked " << *result->person_lock_s << " s after visible";
    if (result->suitcase_lock_s)
      std::cout << "; suitcase locked " << *result->suitcase_lock_s << " s after visible";
    if (result->first_filter_tracking_error_px || result->first_filter_person_lock_s) {
      std::cout << "; the first filter alone:";
      if (result->first_filter_tracking_error_px)
        std::cout << " person " << *result->first_filter_tracking_error_px << " px";
      if (result->first_filter_person_lock_s)
        std::cout << ", locked " << *result->first_filter_person_lock_s << " s";
    }
    std::cout << "\n";
  }
  for (const auto& e : result->events) std::cout << "  " << e << "\n";
  return result->completed ? kExitOk : kExitFailure;
}

}  // namespace

Command addSimCommand(CLI::App& app) {
  auto opt = std::make_shared<SimCliOptions>();
  auto* sub = app.add_subcommand(kName, "Teach and patrol a route in a simulated world, closed loop");
  sub->add_option("--world", opt->world, "World: lab, corridor, office, or a world file")->required();
  sub->add_option("--seed", opt->seed, "Seed (start offset, noise, textures' detail)")->capture_default_str();
  sub->add_option("--out", opt->out, "Output folder")->required();
  sub->add_option("--anomalies", opt->anomalies, "none | suitcase | person | all")->capture_default_str();
  sub->add_option("--lighting", opt->lighting, "none | dim | lamp-off (patrol only)")->capture_default_str();
  sub->add_option("--reference-spacing", opt->spacing, "max (35 cm / 5 deg) | 7cm")->capture_default_str();
  sub->add_option("--odometry-scale", opt->odometry_scale, "Patrol wheel odometry scale error")
      ->capture_default_str();
  opt->lateral =
      sub->add_option("--lateral-offset", opt->lateral_m, "Patrol start offset, m (default from the seed)");
  opt->heading = sub->add_option("--heading-offset", opt->heading_deg, "Patrol start heading error, deg");
  sub->add_option("--rate", opt->rate_hz, "Camera / control rate, Hz")->capture_default_str();
  sub->add_flag("--no-camera-effects", opt->no_effects, "Render without noise, gain, blur, vignetting");
  sub->add_flag("--export-dataset", opt->export_dataset,
                "Write an anomaly dataset (ref/live/truth) into OUT/dataset");
  sub->add_flag("--record", opt->record, "Write annotated frames into OUT/frames");
  sub->add_option("--anomaly-method", opt->anomaly_method,
                  "Anomaly task: diff | sparse | dense | robust | none (default: the configuration's)");
  sub->add_option("--anomaly-config", opt->anomaly_config,
                  "Anomaly detection file (default: the built-in values, as config/anomaly.toml)");
  sub->add_option("--base", opt->base_link,
                  "direct | arcos (the base behind the ARCOS serial protocol on a pty)")
      ->capture_default_str();
  sub->add_flag("--vel2", opt->vel2, "With --base arcos: wheel speeds (VEL2) instead of VEL + RVEL");
  sub->add_flag("--fixed-exposure", opt->fixed_exposure,
                "No automatic gain: lighting changes reach the images");
  return {sub, [opt] { return runSim(*opt); }};
}

}  // namespace vigil::app
