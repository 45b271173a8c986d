#include "vigil/app/event_log.hpp"

#include <cerrno>
#include <cstring>
#include <system_error>

#include <nlohmann/json.hpp>

namespace vigil::app {

Expected<EventLog> EventLog::open(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return makeError("event log: cannot create " + dir.string() + ": " + ec.message());
  EventLog log;
  log.path_ = dir / "events.jsonl";
  log.file_.reset(std::fopen(log.path_.c_str(), "a"));
  if (!log.file_)
    return makeError("event log: cannot open " + log.path_.string() + ": " + std::strerror(errno));
  return log;
}

void EventLog::write(const std::string& line) {
  if (!file_ || !ok_) return;
  // One line per event, flushed at once: a crash or power cut loses at most
  // the line being written, and a reader tailing the file sees it now.
  if (std::fputs(line.c_str(), file_.get()) < 0 || std::fputc('\n', file_.get()) < 0 ||
      std::fflush(file_.get()) != 0)
    ok_ = false;
}

void EventLog::transition(const MissionTransition& t) {
  write(nlohmann::json{{"kind", "transition"},
                       {"t_s", static_cast<double>(t.stamp_ns) / 1e9},
                       {"from", std::string(toString(t.from))},
                       {"to", std::string(toString(t.to))},
                       {"cause", std::string(toString(t.cause))},
                       {"detail", std::string(t.detail.view())}}
            .dump());
}

void EventLog::alarm(const AlarmEvent& e, std::string_view snapshot_file) {
  write(nlohmann::json{{"kind", "alarm"},
                       {"id", e.id},
                       {"t_s", static_cast<double>(e.stamp_ns) / 1e9},
                       {"frame", e.frame_sequence},
                       {"route_distance_m", e.route_distance_m},
                       {"azimuth_deg", e.azimuth_deg},
                       {"elevation_deg", e.elevation_deg},
                       {"x_px", e.x_px},
                       {"y_px", e.y_px},
                       {"weight_share", e.weight_share},
                       {"anomaly_pixels", e.anomaly_pixels},
                       {"method", std::string(e.methodName())},
                       {"snapshot", std::string(snapshot_file)}}
            .dump());
}

void EventLog::note(std::int64_t stamp_ns, std::string_view kind, std::string_view detail) {
  write(nlohmann::json{{"kind", std::string(kind)},
                       {"t_s", static_cast<double>(stamp_ns) / 1e9},
                       {"detail", std::string(detail)}}
            .dump());
}

}  // namespace vigil::app
