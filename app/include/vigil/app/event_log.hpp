#pragma once
// The event log: one JSON object per line (`events.jsonl`) for every mission
// transition with its cause, every fault and every alarm — what the operator
// console and fleet telemetry will read, and what the scenario tests assert.
// Written by the io task only (it formats and allocates; the control and
// safety tasks hand their events over as fixed-size structs).
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "vigil/app/alarm.hpp"
#include "vigil/app/mission.hpp"
#include "vigil/dsp/expected.hpp"

namespace vigil::app {

class EventLog {
 public:
  // Disabled: every write is dropped (no events folder configured).
  EventLog() = default;
  // Appends to dir/events.jsonl (created with the folder when missing).
  static Expected<EventLog> open(const std::filesystem::path& dir);

  bool enabled() const { return file_ != nullptr; }
  // False once a write failed (disk full, folder gone); reported once.
  bool ok() const { return ok_; }
  const std::filesystem::path& path() const { return path_; }

  void transition(const MissionTransition& t);
  void alarm(const AlarmEvent& e, std::string_view snapshot_file);
  // Anything else worth an operator's attention: "refused", "shutdown", ...
  void note(std::int64_t stamp_ns, std::string_view kind, std::string_view detail);

 private:
  void write(const std::string& line);

  struct Closer {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  std::unique_ptr<std::FILE, Closer> file_;
  std::filesystem::path path_;
  bool ok_ = true;
};

}  // namespace vigil::app
