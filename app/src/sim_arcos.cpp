#include "vigil/app/sim_arcos.hpp"

#include <atomic>
#include <chrono>
#include <thread>
#include <utility>

namespace vigil::app {

// The world's base as the controller's plant: the controller's set-point
// goes to the base (its own latency, limits and ramps apply), the base's
// wheel odometry comes back as the controller's encoders.
class SimArcosLink::WorldPlant final : public drivers::hw::ArcosPlant {
 public:
  explicit WorldPlant(drivers::sim::SimSkidSteerBase& robot) : robot_(&robot) {}
  void set(drivers::sim::SimSkidSteerBase& robot) { robot_ = &robot; }
  void command(double linear_mps, double angular_radps, std::int64_t now_ns) override {
    if (robot_->state() == drivers::LifecycleState::kActive)
      robot_->send({now_ns, linear_mps, angular_radps});
  }
  void advance(std::int64_t /*now_ns*/) override {}  // the world steps it
  drivers::hw::ArcosPlantState state() const override {
    drivers::BaseOdometry o;
    if (!robot_->latestOdometry(o)) return {};
    const double half = 0.5 * o.angular_radps * robot_->params().believedTrackM();
    return {o.x_m, o.y_m, o.heading_rad, o.linear_mps - half, o.linear_mps + half, o.stalled};
  }

 private:
  drivers::sim::SimSkidSteerBase* robot_;
};

Expected<std::unique_ptr<SimArcosLink>> SimArcosLink::create(drivers::sim::SimSkidSteerBase& robot,
                                                             const rtos::Clock& clock,
                                                             drivers::hw::PioneerParams params) {
  std::unique_ptr<SimArcosLink> link(new SimArcosLink());
  link->plant_ = std::make_unique<WorldPlant>(robot);
  drivers::hw::ArcosSimulatorParams sp;
  sp.track_m = robot.params().believedTrackM();
  sp.max_linear_mps = robot.params().max_linear_mps;
  sp.max_angular_radps = robot.params().max_angular_radps;
  link->simulator_ = std::make_unique<drivers::hw::ArcosSimulator>(sp, link->plant_.get());
  if (auto r = link->simulator_->start(); !r) return makeError("sim-arcos: " + r.error().message);
  params.device = link->simulator_->devicePath();
  params.track_m = sp.track_m;
  link->pioneer_ = std::make_unique<drivers::hw::PioneerBase>(params, clock);
  // configure() waits (poll) for the controller's echoes: the simulator
  // answers from a thread meanwhile, then the world's task takes it over.
  std::atomic<bool> done{false};
  std::thread answer([&] {
    while (!done.load(std::memory_order_acquire)) {
      link->simulator_->step(clock.now());
      std::this_thread::sleep_for(std::chrono::microseconds(500));
    }
  });
  auto configured = link->pioneer_->configure();
  done.store(true, std::memory_order_release);
  answer.join();
  if (!configured) return makeError("sim-arcos: " + configured.error().message);
  if (auto r = link->pioneer_->activate(); !r) return makeError("sim-arcos: " + r.error().message);
  return link;
}

SimArcosLink::~SimArcosLink() {
  if (pioneer_) pioneer_->shutdown();  // STOP + CLOSE before the pty goes
  // The robot may be gone before us: the controller's power-off stop goes
  // to its own plant.
  if (simulator_) simulator_->setPlant(nullptr);
}

void SimArcosLink::step(std::int64_t now_ns) {
  if (lockstep_) {
    // What the driver wrote since the controller's last cycle is there
    // before this cycle reads (it reads all of it).
    const std::uint64_t written = pioneer_->linkInfo().bytes_written;
    if (written != host_bytes_)
      simulator_->waitReceivable(static_cast<std::size_t>(written - host_bytes_), 5);
    host_bytes_ = written;
  }
  simulator_->step(now_ns);
  const std::uint64_t sent = simulator_->counts().bytes_written;
  if (lockstep_ && sent != sim_bytes_) simulator_->waitDelivered(5);  // and what it sent reaches the driver
  sim_bytes_ = sent;
}

void SimArcosLink::setRobot(drivers::sim::SimSkidSteerBase& robot) {
  plant_->set(robot);
  simulator_->setPlant(plant_.get());
}

}  // namespace vigil::app
