// vigil demo: the main job of `make demo`. A scripted operator teaches a
// route through the office world (rows of study carrels); then the robot
// patrols it on its own from the camera and wheel odometry, with a suitcase
// left on the way and a person walking across, through the real firmware
// tasks in the lockstep simulator. Prints a short summary and names the
// pictures.
#include <iostream>
#include <memory>
#include <string>

#include "vigil/app/cli.hpp"
#include "vigil/app/sim_run.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "demo";

struct DemoOptions {
  std::string out_dir = "build/demo";
  std::uint64_t seed = 1;
  std::string world = "office";
};

int runDemo(const DemoOptions& opt) {
  SimOptions sim;
  sim.world_file = resolveWorld(opt.world);
  sim.seed = opt.seed;
  sim.out_dir = opt.out_dir;
  sim.suitcase = true;
  sim.person = true;
  sim.lateral_offset_m = 0.25;  // put down by hand, not quite on the route
  sim.heading_offset_deg = 8.0;
  auto r = runSimulation(sim);
  if (!r) return badInput(kName, r.error().message);
  const auto& m = r->metrics;
  std::cout << "Vigil demo: " << m["world"].get<std::string>() << " world, seed " << opt.seed << "\n"
            << "  taught " << m["route_length_m"].get<double>() << " m by joystick, "
            << m["references"].get<int>() << " reference images, route file "
            << (std::filesystem::path(opt.out_dir) / "route/route.vgr").string() << "\n"
            << "  patrol from 25 cm off the route, turned 8 deg, with a suitcase and a walking person in the "
               "scene: "
            << (r->completed ? "reached the end of the route" : "did NOT reach the end") << "\n";
  if (r->convergence_m)
    std::cout << "  on the route (lateral < 5 cm) after " << *r->convergence_m << " m; then lateral RMS "
              << 100.0 * r->lateral_rms_m << " cm, along-route RMS " << 100.0 * r->along_route_rms_m
              << " cm, orientation RMS " << r->heading_rms_deg << " deg\n";
  const auto& a = m["anomaly"];
  std::cout << "  anomaly detection (" << a["method"].get<std::string>() << ") and tracking: " << r->alarms
            << " alarm(s): " << r->suitcase_alarms << " on the suitcase, " << r->person_alarms
            << " on the person, " << r->false_alarms << " false";
  if (r->tracking_error_px) std::cout << "; mean tracking error (person) " << *r->tracking_error_px << " px";
  std::cout << "\n  alarm events and snapshots: "
            << (std::filesystem::path(opt.out_dir) / "events/events.jsonl").string() << ", alarm_NNNN.png\n";
  std::cout << "  ran " << r->realtime_factor << "x faster than real time\n"
            << "  pictures: " << (std::filesystem::path(opt.out_dir) / "top_down.png").string() << ", "
            << (std::filesystem::path(opt.out_dir) / "lateral_error.png").string() << "\n"
            << "  figures:  " << (std::filesystem::path(opt.out_dir) / "metrics.json").string()
            << ", trajectory.csv\n";
  for (const auto& e : r->events) std::cout << "  event: " << e << "\n";
  // The demo's promise: the route is repeated and an object left in the
  // scene raises an alarm, with no alarm on anything else.
  return r->completed && r->suitcase_alarms + r->person_alarms >= 1 && r->false_alarms == 0 ? kExitOk
                                                                                            : kExitFailure;
}

}  // namespace

Command addDemoCommand(CLI::App& app) {
  auto opt = std::make_shared<DemoOptions>();
  auto* sub =
      app.add_subcommand(kName, "Teach and patrol the office world in simulation; pictures and figures");
  sub->add_option("--out", opt->out_dir, "Output folder")->capture_default_str();
  sub->add_option("--seed", opt->seed, "Seed")->capture_default_str();
  sub->add_option("--world", opt->world, "World: office, lab, corridor or a world file")
      ->capture_default_str();
  return {sub, [opt] { return runDemo(*opt); }};
}

}  // namespace vigil::app
