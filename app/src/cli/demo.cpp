// vigil demo: a whole teach-and-repeat in a simulated room, closed loop.
//
// 1. Teach: a scripted joystick drives the robot along a waypoint loop while
//    reference panoramas are selected (<= 35 cm, <= 5 deg apart by odometry,
//    paper §3.4) and written to a real route file (crash-safe, checksummed).
// 2. Patrol: the route file is read back, the robot starts off the route
//    (lateral offset, heading error) with biased wheel odometry, and the
//    navigation core (unwarp, patch normalisation, ICC, Markov, Kalman,
//    steering) drives it from rendered mirror images alone.
// Writes trajectory.csv and metrics.json (the route_following block of
// docs/datasets.md's sim format) into --out.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

#include <nlohmann/json.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/cli.hpp"
#include "vigil/app/image_io.hpp"
#include "vigil/app/route_store.hpp"
#include "vigil/drivers/sim_room.hpp"
#include "vigil/dsp/navigator.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace vigil::app {

namespace {

constexpr const char* kName = "demo";
constexpr double kFrameRateHz = 15.0;

struct DemoOptions {
  std::string out_dir = "build/demo";
  std::uint64_t seed = 1;
  double lateral_offset_m = 0.15;
  double heading_offset_deg = 4.0;
  double odometry_scale = 1.03;
};

using drivers::sim::Pose2D;

struct Point {
  double x;
  double y;
};

// The taught loop in the 9 m x 7 m room, with two tight turns.
const std::vector<Point> kWaypoints{{1.8, 1.6}, {6.6, 1.6}, {7.4, 3.4}, {6.4, 5.4},
                                    {2.8, 5.4}, {1.8, 4.4}, {2.6, 3.2}, {4.6, 3.0}};

void integrate(Pose2D& pose, double v_mps, double omega_radps, double dt_s) {
  // Exact unicycle motion over one step (arc).
  const double dtheta = omega_radps * dt_s;
  if (std::abs(dtheta) < 1e-9) {
    pose.x_m += v_mps * dt_s * std::cos(pose.heading_rad);
    pose.y_m += v_mps * dt_s * std::sin(pose.heading_rad);
  } else {
    const double r = v_mps / omega_radps;
    pose.x_m += r * (std::sin(pose.heading_rad + dtheta) - std::sin(pose.heading_rad));
    pose.y_m -= r * (std::cos(pose.heading_rad + dtheta) - std::cos(pose.heading_rad));
  }
  pose.heading_rad += dtheta;
}

// Distance from p to the polyline, and the arc length of the closest point.
std::pair<double, double> closestOnPath(const std::vector<Point>& path, const Point& p) {
  double best = std::numeric_limits<double>::infinity();
  double best_s = 0.0;
  double s = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const double dx = path[i + 1].x - path[i].x;
    const double dy = path[i + 1].y - path[i].y;
    const double len = std::hypot(dx, dy);
    double t = len > 0 ? ((p.x - path[i].x) * dx + (p.y - path[i].y) * dy) / (len * len) : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    const double d = std::hypot(path[i].x + t * dx - p.x, path[i].y + t * dy - p.y);
    if (d < best) {
      best = d;
      best_s = s + t * len;
    }
    s += len;
  }
  return {best, best_s};
}

CameraConfig demoCamera() {
  CameraConfig camera;
  camera.model = dsp::CatadioptricModel{.cx_px = 320.0, .cy_px = 240.0, .r_inner_px = 45.0, .r_outer_px = 230.0,
                                        .elevation_inner_deg = -50.0, .elevation_outer_deg = 30.0, .radius_poly = {}};
  camera.image_width = 640;
  camera.image_height = 480;
  camera.panorama.width = 360;
  camera.panorama.height = 64;
  camera.panorama.elevation_top_deg = 25.0;
  camera.panorama.elevation_bottom_deg = -45.0;
  return camera;
}

int runDemo(const DemoOptions& opt) {
  namespace fs = std::filesystem;
  const auto wall_start = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(opt.out_dir, ec);
  if (ec) return badInput(kName, "cannot create output folder " + opt.out_dir + ": " + ec.message());
  cv::setNumThreads(1);  // as the control task runs

  const CameraConfig camera = demoCamera();
  const auto& mirror = std::get<dsp::CatadioptricModel>(camera.model);
  auto unwarper = dsp::Unwarper::create(camera.model, {camera.image_width, camera.image_height}, camera.panorama);
  if (!unwarper) return badInput(kName, unwarper.error().message);
  const dsp::BilinearRemap front_end(unwarper->mapX(), unwarper->mapY(), unwarper->inputSize(), 3);

  drivers::sim::BoxRoomParams room_params;
  room_params.seed = opt.seed;
  drivers::sim::BoxRoom room(room_params);
  room.setCamera(mirror, {camera.image_width, camera.image_height});
  std::mt19937_64 rng(opt.seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  const double dt = 1.0 / kFrameRateHz;

  // ---- Teach: scripted joystick (pure pursuit on the waypoints). ----
  const fs::path route_path = fs::path(opt.out_dir) / "route.vgr";
  RouteHeaderInfo info;
  info.images.push_back({"nav_grey", camera.panorama.width, camera.panorama.height, CV_8UC1});
  auto writer = RouteWriter::create(route_path, formatCameraConfig(camera), info);
  if (!writer) return badInput(kName, writer.error().message);
  Pose2D truth{kWaypoints[0].x, kWaypoints[0].y, 0.0};
  dsp::OdometryPose odom{truth.x_m, truth.y_m, truth.heading_rad};
  dsp::ReferenceSelector selector;
  std::vector<Point> taught_path;
  cv::Mat raw;
  cv::Mat grey;
  std::size_t target = 1;
  std::uint32_t frame_index = 0;
  auto teachFrame = [&](double time_s) -> Expected<void> {
    dsp::ReferencePose ref;
    if (!selector.update(odom, &ref)) return {};
    room.render(truth, raw);
    front_end.applyLuma(raw, grey);
    RouteReferenceMeta meta{static_cast<std::uint32_t>(writer->count()), ref.distance_m, ref.x_m, ref.y_m,
                            ref.heading_rad, static_cast<std::int64_t>(time_s * 1e9)};
    return writer->append(meta, std::span<const cv::Mat>(&grey, 1));
  };
  double t = 0.0;
  while (target < kWaypoints.size() && t < 600.0) {
    taught_path.push_back({truth.x_m, truth.y_m});
    if (auto r = teachFrame(t); !r) return badInput(kName, r.error().message);
    const Point goal = kWaypoints[target];
    const double dist = std::hypot(goal.x - truth.x_m, goal.y - truth.y_m);
    if (dist < 0.4) {
      ++target;
      continue;
    }
    const double bearing = std::remainder(std::atan2(goal.y - truth.y_m, goal.x - truth.x_m) - truth.heading_rad,
                                          2.0 * std::numbers::pi);
    // A careful operator: 0.25 m/s on straights, 0.15 m/s in turns, no
    // tighter than a 0.5 m radius, so that the route can be repeated at the
    // patrol speeds of paper §3.6.
    const double v = std::abs(bearing) > 0.3 ? 0.15 : 0.25;
    const double omega = std::clamp(1.5 * bearing, -v / 0.5, v / 0.5);
    const Pose2D before = truth;
    integrate(truth, v, omega, dt);
    // Teach odometry: nearly exact wheels (small noise).
    const double ds = std::hypot(truth.x_m - before.x_m, truth.y_m - before.y_m) * (1.0 + 0.005 * unit(rng));
    const double dth = truth.heading_rad - before.heading_rad + 0.0005 * unit(rng);
    odom.x_m += ds * std::cos(odom.heading_rad + 0.5 * dth);
    odom.y_m += ds * std::sin(odom.heading_rad + 0.5 * dth);
    odom.heading_rad += dth;
    t += dt;
    ++frame_index;
  }
  taught_path.push_back({truth.x_m, truth.y_m});
  if (auto r = writer->commit(); !r) return badInput(kName, r.error().message);
  const std::size_t reference_count = writer->count();
  const double teach_time_s = t;

  // ---- Patrol: from the route file, camera and odometry only. ----
  auto reader = RouteReader::open(route_path);
  if (!reader) return badInput(kName, reader.error().message);
  std::vector<dsp::ReferencePose> poses;
  for (const auto& m : reader->metas()) poses.push_back({m.distance_m, m.x_m, m.y_m, m.heading_rad});
  const dsp::RouteGeometry route(poses);
  dsp::Navigator navigator(route, *unwarper);
  dsp::InMemoryReferenceSpectra spectra;
  spectra.spectra().resize(reader->count());
  std::vector<cv::Mat> images;
  for (std::size_t i = 0; i < reader->count(); ++i) {
    if (auto r = reader->loadImages(i, images); !r) return badInput(kName, r.error().message);
    navigator.computeReferenceSpectrum(images[0], spectra.spectra()[i]);
  }

  // Start off the route: to the left of it and turned.
  const double start_heading = 0.0;
  truth = Pose2D{kWaypoints[0].x - opt.lateral_offset_m * std::sin(start_heading),
                 kWaypoints[0].y + opt.lateral_offset_m * std::cos(start_heading),
                 start_heading + opt.heading_offset_deg * std::numbers::pi / 180.0};
  std::ofstream csv(fs::path(opt.out_dir) / "trajectory.csv");
  csv << "t_s,x_m,y_m,heading_rad,d_est_m,theta_delta_est_rad,v_mps,omega_radps,lateral_m,along_err_m\n";
  double v = 0.0;
  double omega = 0.0;
  double travelled = 0.0;
  double convergence_m = -1.0;
  double below_since_m = -1.0;
  std::vector<std::pair<double, double>> errors;  // (travelled, lateral), (along)
  std::vector<double> along_errors;
  double max_step_us = 0.0;
  double sum_step_us = 0.0;
  int frames = 0;
  bool completed = false;
  t = 0.0;
  dsp::OdometryDelta odo{0.0, 0.0};
  while (t < 2.0 * teach_time_s + 60.0) {
    room.render(truth, raw);
    const auto step_start = std::chrono::steady_clock::now();
    const dsp::NavigationState& s = navigator.step(raw, odo, spectra);
    const double step_us =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - step_start).count();
    max_step_us = std::max(max_step_us, step_us);
    sum_step_us += step_us;
    ++frames;
    const auto [lateral, along_true] = closestOnPath(taught_path, {truth.x_m, truth.y_m});
    const double along_err = s.distance_m - along_true;
    csv << t << "," << truth.x_m << "," << truth.y_m << "," << truth.heading_rad << "," << s.distance_m << ","
        << s.theta_delta_rad << "," << s.linear_mps << "," << s.angular_radps << "," << lateral << "," << along_err
        << "\n";
    errors.emplace_back(travelled, lateral);
    along_errors.push_back(along_err);
    if (lateral < 0.05) {
      if (below_since_m < 0.0) below_since_m = travelled;
      if (convergence_m < 0.0 && travelled - below_since_m >= 2.0) convergence_m = below_since_m;
    } else {
      below_since_m = -1.0;
      if (convergence_m >= 0.0 && travelled - convergence_m < 2.0) convergence_m = -1.0;
    }
    if (s.end_of_route) {
      completed = true;
      break;
    }
    // Still until the orientation filter has locked on, then as commanded.
    v = s.linear_mps;
    omega = s.angular_radps;
    const Pose2D before = truth;
    integrate(truth, v, omega, dt);
    const double ds = std::hypot(truth.x_m - before.x_m, truth.y_m - before.y_m);
    travelled += ds;
    // Patrol odometry: scale error (wheel wear, tyre pressure) and noise.
    odo.distance_m = ds * opt.odometry_scale * (1.0 + 0.01 * unit(rng));
    odo.heading_rad = truth.heading_rad - before.heading_rad + 0.001 * unit(rng);
    t += dt;
  }

  double lateral_rms = 0.0;
  double lateral_max = 0.0;
  double along_rms = 0.0;
  int steady = 0;
  double lateral_max_all = 0.0;
  for (std::size_t i = 0; i < errors.size(); ++i) {
    lateral_max_all = std::max(lateral_max_all, errors[i].second);
    if (convergence_m >= 0.0 && errors[i].first >= convergence_m) {
      lateral_rms += errors[i].second * errors[i].second;
      lateral_max = std::max(lateral_max, errors[i].second);
      along_rms += along_errors[i] * along_errors[i];
      ++steady;
    }
  }
  if (steady > 0) {
    lateral_rms = std::sqrt(lateral_rms / steady);
    along_rms = std::sqrt(along_rms / steady);
  }
  nlohmann::json metrics;
  metrics["world"] = "box-room";
  metrics["seed"] = opt.seed;
  metrics["route_length_m"] = route.length_m();
  metrics["references"] = reference_count;
  metrics["sim_time_s"] = teach_time_s + t;
  metrics["wall_time_s"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  auto& rf = metrics["route_following"];
  rf["completed"] = completed;
  rf["convergence_m"] = convergence_m >= 0.0 ? nlohmann::json(convergence_m) : nlohmann::json(nullptr);
  rf["lateral_rms_m"] = steady > 0 ? nlohmann::json(lateral_rms) : nlohmann::json(nullptr);
  rf["lateral_max_m"] = steady > 0 ? nlohmann::json(lateral_max) : nlohmann::json(nullptr);
  rf["along_route_rms_m"] = steady > 0 ? nlohmann::json(along_rms) : nlohmann::json(nullptr);
  rf["lateral_max_m_all"] = lateral_max_all;
  rf["safe_stops"] = 0;
  metrics["timing"]["control_compute_us_mean"] = frames > 0 ? sum_step_us / frames : 0.0;
  metrics["timing"]["control_compute_us_max"] = max_step_us;
  std::ofstream(fs::path(opt.out_dir) / "metrics.json") << metrics.dump(2) << "\n";
  if (auto w = writeImage(fs::path(opt.out_dir) / "last_frame.png", raw); !w) std::cerr << w.error().message << "\n";

  std::cout << "vigil demo: taught " << route.length_m() << " m (" << reference_count << " references, route file "
            << route_path.string() << ")\n"
            << "  patrol from " << opt.lateral_offset_m << " m off the route, " << opt.heading_offset_deg
            << " deg turned, odometry scale " << opt.odometry_scale << ": "
            << (completed ? "reached the end of the route" : "did NOT reach the end") << "\n"
            << "  converged (lateral < 5 cm) after "
            << (convergence_m >= 0.0 ? std::to_string(convergence_m) + " m" : std::string("never"))
            << "; steady state lateral RMS " << lateral_rms * 100.0 << " cm, max " << lateral_max * 100.0
            << " cm, along-route RMS " << along_rms * 100.0 << " cm\n"
            << "  navigation step " << (frames > 0 ? sum_step_us / frames : 0.0) << " us mean per frame\n"
            << "  wrote " << (fs::path(opt.out_dir) / "metrics.json").string() << " and trajectory.csv\n";
  return completed ? kExitOk : kExitFailure;
}

}  // namespace

Command addDemoCommand(CLI::App& app) {
  auto opt = std::make_shared<DemoOptions>();
  auto* sub = app.add_subcommand(kName, "Teach a route in a simulated room, then patrol it closed-loop from the camera");
  sub->add_option("--out", opt->out_dir, "Output folder (route file, trajectory.csv, metrics.json)")
      ->capture_default_str();
  sub->add_option("--seed", opt->seed, "World and noise seed")->capture_default_str();
  sub->add_option("--lateral-offset", opt->lateral_offset_m, "Patrol start offset to the left of the route (m)")
      ->capture_default_str();
  sub->add_option("--heading-offset", opt->heading_offset_deg, "Patrol start heading error (deg)")
      ->capture_default_str();
  sub->add_option("--odometry-scale", opt->odometry_scale, "Patrol wheel odometry scale error")->capture_default_str();
  return {sub, [opt] { return runDemo(*opt); }};
}

}  // namespace vigil::app
