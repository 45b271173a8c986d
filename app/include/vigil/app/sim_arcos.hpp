#pragma once
// The simulated world's base behind the real serial protocol: the world's
// SimSkidSteerBase is the plant of an ARCOS controller simulator on a pty,
// and the firmware drives it through PioneerBase, the same driver that
// drives a P3-AT on /dev/ttyUSB0 (docs/drivers-serial.md):
//
//   world (SimSkidSteerBase) <- ArcosSimulator <- pty -> PioneerBase <- firmware
//
// The world's task calls step() after its physics (the controller's cycle);
// the firmware's io task calls the driver's service(). Used by `vigil sim
// --base arcos` and `[base] backend = "sim-arcos"`.
#include <cstdint>
#include <memory>

#include "vigil/drivers/hw/arcos_simulator.hpp"
#include "vigil/drivers/hw/pioneer_base.hpp"
#include "vigil/drivers/sim/sim_skid_steer_base.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::app {

class SimArcosLink {
 public:
  // Opens the pty, configures and activates the driver against the
  // simulator (SYNC handshake, OPEN, HOSTBAUD, SETO, ENABLE). `robot` must
  // be configured and active and outlive this; params.device is replaced by
  // the pty's path, params.track_m by the robot's believed track.
  static Expected<std::unique_ptr<SimArcosLink>> create(drivers::sim::SimSkidSteerBase& robot,
                                                        const rtos::Clock& clock,
                                                        drivers::hw::PioneerParams params);
  ~SimArcosLink();

  // What the firmware talks to.
  drivers::hw::PioneerBase& base() { return *pioneer_; }
  drivers::hw::ArcosSimulator& simulator() { return *simulator_; }
  // The robot was swapped (carried to the start): the controller drives the
  // new one, its position counters carry on.
  void setRobot(drivers::sim::SimSkidSteerBase& robot);
  // The controller's cycle, after the world's physics step. In lockstep
  // (setLockstep(true), the default; one thread runs every task) simulated
  // time does not wait for the kernel to move the bytes through the pty:
  // step() waits (at most 5 ms of wall time each way) until what the driver
  // wrote is readable by the controller and what the controller wrote is
  // readable by the driver, so that a run does not depend on the load.
  void step(std::int64_t now_ns);
  void setLockstep(bool lockstep) { lockstep_ = lockstep; }

 private:
  class WorldPlant;
  SimArcosLink() = default;
  std::unique_ptr<WorldPlant> plant_;
  std::unique_ptr<drivers::hw::ArcosSimulator> simulator_;
  std::unique_ptr<drivers::hw::PioneerBase> pioneer_;
  std::uint64_t sim_bytes_ = 0;
  std::uint64_t host_bytes_ = 0;
  bool lockstep_ = true;
};

}  // namespace vigil::app
